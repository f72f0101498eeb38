// What every subcommand of the CLI shares: errors printed as "frametree: CODE: message" with
// the exit code of their class, usage lines, output, the connection from the flags, and the
// lookup time of --at / --latest_common.
#ifndef FRAMETREE_CLIENT_CLI_COMMON_H_
#define FRAMETREE_CLIENT_CLI_COMMON_H_

#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/client.h"
#include "frametree/core/frame_tree_types.h"

namespace frametree::cli {

// The environment variable `name`, or `fallback` when it is unset or empty.
std::string Env(const char* name, const char* fallback = "");

// Prints the error and returns its exit code (client/exit_codes.h).
int Fail(const absl::Status& status);
// Prints the usage line of a subcommand and returns kExitUsage.
int Usage(const std::string& synopsis);
void Print(const std::string& text);
void PrintJson(const nlohmann::json& j);

// A client of --server with the TLS, token and timeout flags.
absl::StatusOr<std::unique_ptr<Client>> Connect();
// --at / --latest_common as a LookupTime.
absl::StatusOr<LookupTime> TimeFromFlags();
// The time a lookup used, or what "latest" meant when it used none.
std::string TimeText(const std::optional<TimeNs>& t);

}  // namespace frametree::cli

#endif  // FRAMETREE_CLIENT_CLI_COMMON_H_
