// `frametree lookup TARGET SOURCE`: X_TARGET_SOURCE, as text or JSON.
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

int Lookup(const std::vector<std::string>& args) {
  if (args.size() != 2) {
    return Usage(
        "lookup TARGET SOURCE [--at=TIME | --latest_common] [--at_revision=R] [--matrix] "
        "[--path]");
  }
  absl::StatusOr<LookupTime> time = TimeFromFlags();
  if (!time.ok()) return Fail(time.status());
  LookupQuery query;
  query.target = args[0];
  query.source = args[1];
  query.time = *time;
  query.include_path = absl::GetFlag(FLAGS_path);
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<LookupResult> result = (*client)->Lookup(query, absl::GetFlag(FLAGS_at_revision));
  if (!result.ok()) return Fail(result.status());
  if (absl::GetFlag(FLAGS_json)) {
    json j = TransformJson(result->X_TS, absl::GetFlag(FLAGS_matrix));
    j["target"] = query.target;
    j["source"] = query.source;
    j["revision"] = result->revision;
    j["time"] = result->time_ns ? json(FormatTime(*result->time_ns)) : json();
    if (query.include_path) j["path"] = result->path;
    PrintJson(j);
    return client::kExitOk;
  }
  std::string out =
      absl::StrCat("X_", query.target, "_", query.source, ": p_", query.target, " = X_",
                   query.target, "_", query.source, " * p_", query.source, "\n");
  absl::StrAppend(&out, "revision         ", result->revision, "\n");
  absl::StrAppend(&out, "time             ", TimeText(result->time_ns), "\n");
  absl::StrAppend(&out, TransformText(result->X_TS, absl::GetFlag(FLAGS_matrix)));
  if (query.include_path)
    absl::StrAppend(&out, "path             ", absl::StrJoin(result->path, " -> "), "\n");
  Print(out);
  return client::kExitOk;
}

}  // namespace frametree::cli
