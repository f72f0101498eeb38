// `frametree delete NAME...`: frames, with --recursive whole subtrees.
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "client/cli_commands.h"
#include "client/cli_common.h"
#include "client/cli_flags.h"
#include "client/cli_format.h"
#include "client/client.h"
#include "client/exit_codes.h"

namespace frametree::cli {

using nlohmann::json;

int Delete(const std::vector<std::string>& args) {
  if (args.empty()) return Usage("delete NAME... [--recursive]");
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<DeleteResult> result =
      (*client)->DeleteFrames(args, absl::GetFlag(FLAGS_recursive));
  if (!result.ok()) return Fail(result.status());
  if (absl::GetFlag(FLAGS_json)) {
    PrintJson({{"deleted", result->deleted}, {"revision", result->revision}});
  } else {
    std::printf("deleted %s: revision %lld\n", absl::StrJoin(result->deleted, ", ").c_str(),
                static_cast<long long>(result->revision));
  }
  return client::kExitOk;
}

}  // namespace frametree::cli
