// `frametree get NAME`: one frame as stored: pose, kind, samples, authority.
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

int Get(const std::vector<std::string>& args) {
  if (args.size() != 1) return Usage("get NAME [--at_revision=R]");
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<FrameAt> got = (*client)->GetFrame(args[0], absl::GetFlag(FLAGS_at_revision));
  if (!got.ok()) return Fail(got.status());
  const FrameInfo& f = got->frame;
  if (absl::GetFlag(FLAGS_json)) {
    json j = FrameJson(f);
    j["revision"] = got->revision;
    PrintJson(j);
    return client::kExitOk;
  }
  std::string out;
  absl::StrAppend(&out, "frame            ", f.name, "\n");
  absl::StrAppend(&out, "parent           ", f.parent.empty() ? "(root)" : f.parent, "\n");
  absl::StrAppend(&out, "kind             ", KindName(f.kind), "\n");
  absl::StrAppend(&out, "pose             X_", f.parent.empty() ? "root" : f.parent, "_", f.name,
                  f.kind == FrameKind::kDynamic ? " (newest sample)" : "", "\n");
  absl::StrAppend(&out, TransformText(f.X_PC, absl::GetFlag(FLAGS_matrix)));
  if (f.kind == FrameKind::kDynamic) {
    absl::StrAppend(&out, "samples          ", f.sample_count, "\n");
    if (f.oldest_stamp_ns)
      absl::StrAppend(&out, "oldest stamp     ", FormatTime(*f.oldest_stamp_ns), "\n");
    if (f.newest_stamp_ns)
      absl::StrAppend(&out, "newest stamp     ", FormatTime(*f.newest_stamp_ns), "\n");
    if (f.history) {
      absl::StrAppend(&out, "history          ", FormatDurationNs(f.history->window_ns),
                      ", at most ", f.history->max_samples, " samples\n");
    }
    absl::StrAppend(&out, "time to live     ", f.ttl_ns ? FormatDurationNs(*f.ttl_ns) : "none",
                    "\n");
  }
  absl::StrAppend(&out, "children         ", f.child_count, "\n");
  absl::StrAppend(&out, "depth            ", f.depth, "\n");
  absl::StrAppend(&out, "authority        ", f.authority.empty() ? "(none)" : f.authority, "\n");
  absl::StrAppend(&out, "modified at      revision ", f.modified_revision, "\n");
  absl::StrAppend(&out, "read at          revision ", got->revision, "\n");
  Print(out);
  return client::kExitOk;
}

}  // namespace frametree::cli
