// `frametree health [SERVICE]`: the grpc.health.v1 serving status.
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "client/cli_commands.h"
#include "client/cli_common.h"
#include "client/cli_flags.h"
#include "client/cli_format.h"
#include "client/client.h"
#include "client/exit_codes.h"

namespace frametree::cli {

using nlohmann::json;

int Health(const std::vector<std::string>& args) {
  if (args.size() > 1) return Usage("health [SERVICE]");
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<std::string> status = (*client)->Health(args.empty() ? "" : args[0]);
  if (!status.ok()) return Fail(status.status());
  const std::string server = absl::GetFlag(FLAGS_server);
  if (absl::GetFlag(FLAGS_json)) {
    PrintJson({{"server", server}, {"status", *status}});
  } else {
    std::printf("%s %s\n", server.c_str(), status->c_str());
  }
  return *status == "SERVING" ? client::kExitOk : client::kExitUnavailable;
}

}  // namespace frametree::cli
