// `frametree watch [TARGET SOURCE]`: tree changes, or the changes of one transform.
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "client/cli_commands.h"
#include "client/cli_common.h"
#include "client/cli_flags.h"
#include "client/cli_format.h"
#include "client/client.h"
#include "client/exit_codes.h"

namespace frametree::cli {

using nlohmann::json;

int Watch(const std::vector<std::string>& args) {
  if (args.size() != 0 && args.size() != 2) {
    return Usage(
        "watch [TARGET SOURCE] [--root=FRAME] [--from_revision=R] [--count=N] [--duration=D] "
        "(no frames: the tree's changes; TARGET SOURCE: X_TARGET_SOURCE on every change)");
  }
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  const int64_t max_events = absl::GetFlag(FLAGS_count);
  const bool as_json = absl::GetFlag(FLAGS_json);
  int64_t events = 0;
  WatchOptions watch_options;
  if (absl::GetFlag(FLAGS_duration) != absl::InfiniteDuration()) {
    watch_options.call.deadline = absl::Now() + absl::GetFlag(FLAGS_duration);
  }
  // About half a minute of consecutive failed reconnections (backoff 0.1 s doubling to 2 s),
  // then exit 3: a server that stays away is an error, not something to wait for forever.
  watch_options.reconnect = RetryPolicy::Backoff(20, absl::Milliseconds(100), absl::Seconds(2));
  watch_options.on_disconnect = [](const absl::Status& status) {
    std::fprintf(stderr, "frametree: watch interrupted (%s: %s); reconnecting\n",
                 StatusCodeName(status.code()), std::string(status.message()).c_str());
  };
  std::unique_ptr<frametree::Watch> watch;
  if (args.empty()) {
    WatchTreeOptions options;
    options.root = absl::GetFlag(FLAGS_root);
    options.start_after_revision = absl::GetFlag(FLAGS_from_revision);
    options.watch = watch_options;
    watch = (*client)->WatchTree(options, [&](const TreeEvent& e) {
      if (as_json) {
        json changes = json::array();
        for (const TreeChange& c : e.changes) {
          json fj = FrameJson(c.frame);
          changes.push_back({{"kind", ChangeKindName(c.kind)}, {"frame", fj}});
        }
        PrintJson({{"revision", e.revision},
                   {"commit_time", FormatTime(e.commit_time_ns)},
                   {"authority", e.authority},
                   {"snapshot", e.snapshot},
                   {"changes", changes}});
      } else {
        std::vector<std::string> parts;
        for (const TreeChange& c : e.changes) {
          std::string part = absl::StrCat(ChangeKindName(c.kind), " ", c.frame.name);
          if (c.kind != TreeChangeKind::kDeleted && c.kind != TreeChangeKind::kExpired) {
            absl::StrAppend(&part, " (", c.frame.parent.empty() ? "root" : c.frame.parent, ": ",
                            PoseSummary(c.frame.X_PC), ")");
          }
          parts.push_back(part);
        }
        std::printf("revision %lld%s%s: %s\n", static_cast<long long>(e.revision),
                    e.snapshot ? " snapshot" : "",
                    e.authority.empty() ? "" : absl::StrCat(" by ", e.authority).c_str(),
                    parts.empty() ? "(no frames)" : absl::StrJoin(parts, "; ").c_str());
      }
      std::fflush(stdout);
      return max_events == 0 || ++events < max_events;
    });
  } else {
    absl::StatusOr<LookupTime> time = TimeFromFlags();
    if (!time.ok()) return Fail(time.status());
    if (time->mode == LookupTime::Mode::kAt) {
      return Fail(absl::InvalidArgumentError("watch follows the newest revision: no --at"));
    }
    WatchTransformOptions options;
    options.mode = time->mode;
    options.watch = watch_options;
    const std::string target = args[0];
    const std::string source = args[1];
    watch = (*client)->WatchTransform(
        target, source, options, [&, target, source](const TransformEvent& e) {
          if (as_json) {
            json j;
            if (e.value.ok()) {
              j = TransformJson(e.value->X_TS, false);
              j["time"] = e.value->time_ns ? json(FormatTime(*e.value->time_ns)) : json();
            } else {
              j["error"] = {{"code", StatusCodeName(e.value.status().code())},
                            {"message", std::string(e.value.status().message())}};
            }
            j["target"] = target;
            j["source"] = source;
            j["revision"] = e.revision;
            PrintJson(j);
          } else if (e.value.ok()) {
            const RigidTransform X = e.value->X_TS.Canonicalized();
            std::printf("revision %lld X_%s_%s t=%s q=%s\n", static_cast<long long>(e.revision),
                        target.c_str(), source.c_str(), Vec(X.translation()).c_str(),
                        Quat(X.rotation()).c_str());
          } else {
            std::printf("revision %lld X_%s_%s error %s: %s\n", static_cast<long long>(e.revision),
                        target.c_str(), source.c_str(), StatusCodeName(e.value.status().code()),
                        std::string(e.value.status().message()).c_str());
          }
          std::fflush(stdout);
          return max_events == 0 || ++events < max_events;
        });
  }
  absl::Status status = watch->Wait();
  // Running for --duration and stopping then is what was asked: success.
  if (status.code() == absl::StatusCode::kDeadlineExceeded && watch_options.call.deadline) {
    return client::kExitOk;
  }
  if (!status.ok()) return Fail(status);
  return client::kExitOk;
}

}  // namespace frametree::cli
