// frametree-load's child processes (the echo server, the mixed run's clients): this binary run
// again with another --role, its stdin and stdout on pipes.
#ifndef FRAMETREE_BENCH_LOAD_CHILD_PROCESS_H_
#define FRAMETREE_BENCH_LOAD_CHILD_PROCESS_H_

#include <sys/types.h>

#include <cstdio>
#include <string>
#include <vector>

namespace frametree::load {

struct Child {
  pid_t pid = -1;
  FILE* out = nullptr;  // its stdout
  int in = -1;          // its stdin (closing it ends the echo server)
};

// Starts /proc/self/exe with `args`; exits if it cannot.
Child Spawn(const std::vector<std::string>& args);
// One line of `f`, without its newline (what there is at EOF).
std::string ReadLine(FILE* f);
// Closes the child's stdin and stdout and waits for it to exit.
void Reap(Child& child);

}  // namespace frametree::load

#endif  // FRAMETREE_BENCH_LOAD_CHILD_PROCESS_H_
