// The CLI's subcommands, one file each (cli_<name>.cc; load in cli_load.cc). Each takes the
// positional arguments after its name and returns the process's exit code.
#ifndef FRAMETREE_CLIENT_CLI_COMMANDS_H_
#define FRAMETREE_CLIENT_CLI_COMMANDS_H_

#include <string>
#include <vector>

namespace frametree::cli {

using Args = std::vector<std::string>;

int Put(const Args& args);
int Load(const Args& args);
int Delete(const Args& args);
int Get(const Args& args);
int Tree(const Args& args);
int Lookup(const Args& args);
int Compose(const Args& args);
int Apply(const Args& args);
int Stats(const Args& args);
int Health(const Args& args);
int Watch(const Args& args);
int Mirror(const Args& args);

}  // namespace frametree::cli

#endif  // FRAMETREE_CLIENT_CLI_COMMANDS_H_
