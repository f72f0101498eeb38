// `frametree stats`: the server's counters.
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/cli_commands.h"
#include "client/cli_common.h"
#include "client/cli_flags.h"
#include "client/cli_format.h"
#include "client/client.h"
#include "client/exit_codes.h"

namespace frametree::cli {

using nlohmann::json;

int Stats(const std::vector<std::string>& args) {
  if (!args.empty()) return Usage("stats");
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<ServerStats> s = (*client)->GetStats();
  if (!s.ok()) return Fail(s.status());
  if (absl::GetFlag(FLAGS_json)) {
    json methods = json::array();
    for (const MethodStats& m : s->methods) {
      methods.push_back({{"method", m.method}, {"calls", m.calls}, {"errors", m.errors}});
    }
    PrintJson({{"revision", s->revision},
               {"frames", s->frames},
               {"samples", s->samples},
               {"oldest_retained_revision", s->oldest_retained_revision},
               {"retained_revisions", s->retained_revisions},
               {"watchers", s->watchers},
               {"start_time", FormatTime(s->start_time_ns)},
               {"methods", methods}});
    return client::kExitOk;
  }
  std::string out;
  absl::StrAppend(&out, "revision                  ", s->revision, "\n");
  absl::StrAppend(&out, "frames                    ", s->frames, "\n");
  absl::StrAppend(&out, "samples                   ", s->samples, "\n");
  absl::StrAppend(&out, "oldest retained revision  ", s->oldest_retained_revision, "\n");
  absl::StrAppend(&out, "retained revisions        ", s->retained_revisions, "\n");
  absl::StrAppend(&out, "watchers                  ", s->watchers, "\n");
  absl::StrAppend(&out, "started                   ", FormatTime(s->start_time_ns), "\n");
  if (!s->methods.empty()) absl::StrAppend(&out, "method                    calls  errors\n");
  for (const MethodStats& m : s->methods) {
    absl::StrAppend(&out, absl::StrFormat("  %-22s %7d %7d\n", m.method, m.calls, m.errors));
  }
  Print(out);
  return client::kExitOk;
}

}  // namespace frametree::cli
