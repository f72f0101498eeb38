// `frametree mirror [ROOT]`: a Mirror of the tree (or of ROOT's subtree) in this process, and
// one status line per --interval until interrupted (SIGINT, SIGTERM) or after --count lines.
#include <signal.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "client/cli_commands.h"
#include "client/cli_common.h"
#include "client/cli_flags.h"
#include "client/client.h"
#include "client/exit_codes.h"
#include "client/mirror.h"

namespace frametree::cli {

using nlohmann::json;

namespace {

std::atomic<int> stop_signal{0};
static_assert(std::atomic<int>::is_always_lock_free);

extern "C" void OnStopSignal(int sig) { stop_signal.store(sig, std::memory_order_relaxed); }

void InstallStopHandlers() {
  struct sigaction action = {};
  action.sa_handler = OnStopSignal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

bool Stopped() { return stop_signal.load(std::memory_order_relaxed) != 0; }

// Sleeps until `until` or a stop signal, whichever comes first; false on a signal.
bool SleepUntil(absl::Time until) {
  while (!Stopped()) {
    const absl::Duration left = until - absl::Now();
    if (left <= absl::ZeroDuration()) return true;
    absl::SleepFor(std::min(left, absl::Milliseconds(20)));
  }
  return false;
}

std::string Bytes(std::size_t bytes) {
  static constexpr const char* kUnits[] = {"KiB", "MiB", "GiB", "TiB"};
  if (bytes < 1024) return absl::StrCat(bytes, " B");
  double v = static_cast<double>(bytes) / 1024;
  size_t unit = 0;
  while (v >= 1024 && unit + 1 < std::size(kUnits)) {
    v /= 1024;
    ++unit;
  }
  return absl::StrFormat("%.1f %s", v, kUnits[unit]);
}

// Errors a retry does not mend: before its first copy, the mirror would retry them forever.
bool Permanent(const absl::Status& status) {
  switch (status.code()) {
    case absl::StatusCode::kInvalidArgument:
    case absl::StatusCode::kNotFound:
    case absl::StatusCode::kUnauthenticated:
    case absl::StatusCode::kPermissionDenied:
      return true;
    default:
      return false;
  }
}

constexpr char kSynopsis[] =
    "mirror [ROOT] [--interval=1s] [--count=N] [--staleness_bound=D] [--retained_revisions=N] "
    "(a copy of the tree, or of ROOT's subtree, in this process: one status line per interval)";

}  // namespace

int Mirror(const std::vector<std::string>& args) {
  if (args.size() > 1) return Usage(kSynopsis);
  std::string root = args.empty() ? "" : args[0];
  if (const std::string flag_root = absl::GetFlag(FLAGS_root); !flag_root.empty()) {
    if (!args.empty() && flag_root != root) return Usage(kSynopsis);
    root = flag_root;
  }
  const absl::Duration interval = absl::GetFlag(FLAGS_interval);
  if (interval <= absl::ZeroDuration() || interval == absl::InfiniteDuration()) {
    return Fail(absl::InvalidArgumentError(absl::StrCat(
        "--interval: must be a finite duration > 0, not ", absl::FormatDuration(interval))));
  }
  const int64_t count = absl::GetFlag(FLAGS_count);
  if (count < 0) {
    return Fail(absl::InvalidArgumentError(
        absl::StrCat("--count: must be >= 0 (0 = until interrupted), not ", count)));
  }
  MirrorOptions options;
  options.root = root;
  options.staleness_bound = absl::GetFlag(FLAGS_staleness_bound);
  if (options.staleness_bound < absl::ZeroDuration() ||
      options.staleness_bound == absl::InfiniteDuration()) {
    return Fail(absl::InvalidArgumentError(
        absl::StrCat("--staleness_bound: must be a finite duration >= 0 (0 = none), not ",
                     absl::FormatDuration(options.staleness_bound))));
  }
  options.retained_revisions = absl::GetFlag(FLAGS_retained_revisions);
  if (options.retained_revisions < 1) {
    return Fail(absl::InvalidArgumentError(
        absl::StrCat("--retained_revisions: must be >= 1, not ", options.retained_revisions)));
  }
  if (options.staleness_bound > absl::ZeroDuration() &&
      options.staleness_bound <= options.keepalive) {
    std::fprintf(stderr,
                 "frametree: warning: --staleness_bound=%s is not above the stream's keepalive "
                 "(%s): an idle mirror will count as stale between keepalives\n",
                 absl::FormatDuration(options.staleness_bound).c_str(),
                 absl::FormatDuration(options.keepalive).c_str());
  }

  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  InstallStopHandlers();
  const bool as_json = absl::GetFlag(FLAGS_json);
  const bool bounded = options.staleness_bound > absl::ZeroDuration();
  const absl::Duration staleness_bound = options.staleness_bound;
  std::unique_ptr<frametree::Mirror> mirror =
      frametree::Mirror::Start(**client, std::move(options));

  const absl::Time start = absl::Now();
  for (int64_t lines = 0; count == 0 || lines < count; ++lines) {
    if (!SleepUntil(start + interval * (lines + 1))) break;
    const MirrorStatus s = mirror->status();
    // Before the first copy, an error no retry mends (a bad or missing ROOT, a refused
    // credential) ends the command instead of a status line repeating it for ever.
    if (s.revision == 0 && s.state == MirrorStatus::State::kConnecting && Permanent(s.last_error)) {
      return Fail(s.last_error);
    }
    const bool known_age = s.age != absl::InfiniteDuration();
    const bool stale = bounded && (!known_age || s.age > staleness_bound);
    if (as_json) {
      json j = {{"state", MirrorStateName(s.state)},
                {"revision", s.revision},
                {"server_revision", s.server_revision},
                {"behind", s.behind},
                {"behind_s", absl::ToDoubleSeconds(s.behind_for)},
                {"age_s", known_age ? json(absl::ToDoubleSeconds(s.age)) : json()},
                {"frames", s.frames},
                {"bytes", s.approximate_bytes},
                {"resyncs", s.resyncs},
                {"reconnects", s.reconnects},
                {"incarnation", s.incarnation},
                {"last_error", json()}};
      if (!s.last_error.ok()) {
        j["last_error"] = {{"code", StatusCodeName(s.last_error.code())},
                           {"message", std::string(s.last_error.message())}};
      }
      if (bounded) j["stale"] = stale;
      PrintJson(j);
    } else {
      std::string line = absl::StrCat(
          "revision ", s.revision, "  server ", s.server_revision, "  behind ", s.behind,
          s.behind > 0 ? absl::StrFormat(" (%.2fs)", absl::ToDoubleSeconds(s.behind_for))
                       : std::string(),
          "  age ",
          known_age ? absl::StrFormat("%.2fs", absl::ToDoubleSeconds(s.age)) : std::string("-"),
          "  frames ", s.frames, "  memory ", Bytes(s.approximate_bytes), "  state ",
          MirrorStateName(s.state), stale ? " (stale)" : "", "  resyncs ", s.resyncs,
          "  reconnects ", s.reconnects, "  incarnation ",
          s.incarnation.empty() ? std::string("-") : s.incarnation);
      if (!s.last_error.ok()) {
        absl::StrAppend(&line, "  last error ", StatusCodeName(s.last_error.code()), ": ",
                        s.last_error.message());
      }
      line += "\n";
      Print(line);
    }
    std::fflush(stdout);
  }
  // Interrupted or done: stopping the mirror ends its stream and joins its thread.
  mirror.reset();
  return client::kExitOk;
}

}  // namespace frametree::cli
