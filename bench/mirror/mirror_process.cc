// One process holding a frametree::Mirror of a server, for the process-level mirror benchmarks
// (bench/mirror/mirror_processes.py). It connects to --target, starts a Mirror, waits for its
// first copy, waits --settle more, and prints one JSON line: the mirror's status and this
// process's VmRSS and VmHWM (/proc/self/status). It then stays up, reading commands from stdin,
// one a line, each answered with one JSON line:
//   start    start a Mirror (if none is running) and answer as above once it is synced
//   stop     destroy the Mirror (its stream ends), then answer with the memory
//   status   the running Mirror's status and the memory, at once
//   wait R   wait (up to --sync_timeout) until the Mirror has applied revision R, then status
//   trim     malloc_trim(0) (free heap back to the system), then answer with the memory: what
//            the process holds beside what its allocator keeps
// It exits 0 when stdin closes (or on SIGTERM/SIGINT, by their default action). With
// --no_start it waits for "start" before the first Mirror.
#include <malloc.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "client/client.h"
#include "client/mirror.h"
#include "nlohmann/json.hpp"

ABSL_FLAG(std::string, target, "127.0.0.1:50051", "the server, HOST:PORT");
ABSL_FLAG(absl::Duration, sync_timeout, absl::Seconds(300),
          "how long a first sync or a wait for a revision may take");
ABSL_FLAG(absl::Duration, settle, absl::Seconds(1),
          "wait this long after the first sync before reading the memory");
ABSL_FLAG(bool, no_start, false, "wait for a 'start' command before the first Mirror");

namespace frametree {
namespace {

using json = nlohmann::json;

// VmRSS and VmHWM of this process, bytes (-1 if not found).
void AddMemory(json& out) {
  std::ifstream in("/proc/self/status");
  int64_t rss = -1, hwm = -1;
  for (std::string line; std::getline(in, line);) {
    for (auto [key, value] : {std::pair<absl::string_view, int64_t*>{"VmRSS:", &rss},
                              std::pair<absl::string_view, int64_t*>{"VmHWM:", &hwm}}) {
      if (!absl::StartsWith(line, key)) continue;
      absl::string_view rest =
          absl::StripAsciiWhitespace(absl::string_view(line).substr(key.size()));
      rest = rest.substr(0, rest.find(' '));
      int64_t kb = 0;
      if (absl::SimpleAtoi(rest, &kb)) *value = kb * 1024;
    }
  }
  out["rss_bytes"] = rss;
  out["hwm_bytes"] = hwm;
}

void AddStatus(json& out, const Mirror& mirror) {
  const MirrorStatus s = mirror.status();
  out["state"] = MirrorStateName(s.state);
  out["revision"] = s.revision;
  out["server_revision"] = s.server_revision;
  out["behind"] = s.behind;
  out["frames"] = s.frames;
  out["approximate_bytes"] = s.approximate_bytes;
  out["resyncs"] = s.resyncs;
  out["reconnects"] = s.reconnects;
  out["first_sync_s"] = absl::ToDoubleSeconds(s.first_sync);
  out["largest_message_bytes"] = s.largest_message_bytes;
  if (!s.last_error.ok()) out["last_error"] = s.last_error.ToString();
}

void Print(json out) {
  out["pid"] = static_cast<int64_t>(getpid());
  AddMemory(out);
  std::cout << out.dump() << std::endl;
}

void PrintError(const std::string& event, const absl::Status& status) {
  Print({{"event", event}, {"error", status.ToString()}});
}

class Process {
 public:
  explicit Process(std::unique_ptr<Client> client) : client_(std::move(client)) {}

  void Start() {
    if (mirror_ == nullptr) {
      started_ = absl::Now();
      mirror_ = Mirror::Start(*client_);
    }
    const absl::Status s = mirror_->WaitUntilSynced(started_ + absl::GetFlag(FLAGS_sync_timeout));
    if (!s.ok()) return PrintError("synced", s);
    const absl::Duration synced = absl::Now() - started_;
    absl::SleepFor(absl::GetFlag(FLAGS_settle));
    json out = {{"event", "synced"}, {"wait_until_synced_s", absl::ToDoubleSeconds(synced)}};
    AddStatus(out, *mirror_);
    Print(out);
  }

  void Stop() {
    mirror_.reset();
    Print({{"event", "stopped"}});
  }

  void Status() {
    if (mirror_ == nullptr) return PrintError("status", absl::FailedPreconditionError("no mirror"));
    json out = {{"event", "status"}};
    AddStatus(out, *mirror_);
    Print(out);
  }

  void Wait(absl::string_view arg) {
    int64_t revision = 0;
    if (!absl::SimpleAtoi(arg, &revision)) {
      return PrintError("status", absl::InvalidArgumentError(absl::StrCat("wait '", arg, "'")));
    }
    if (mirror_ == nullptr) return PrintError("status", absl::FailedPreconditionError("no mirror"));
    const absl::Status s =
        mirror_->WaitForRevision(revision, absl::Now() + absl::GetFlag(FLAGS_sync_timeout));
    if (!s.ok()) return PrintError("status", s);
    Status();
  }

 private:
  std::unique_ptr<Client> client_;
  std::unique_ptr<Mirror> mirror_;
  absl::Time started_;
};

int Main() {
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(absl::GetFlag(FLAGS_target));
  if (!client.ok()) {
    PrintError("synced", client.status());
    return 1;
  }
  Process process(*std::move(client));
  if (!absl::GetFlag(FLAGS_no_start)) process.Start();
  for (std::string line; std::getline(std::cin, line);) {
    const absl::string_view command = absl::StripAsciiWhitespace(line);
    if (command == "start") {
      process.Start();
    } else if (command == "stop") {
      process.Stop();
    } else if (command == "trim") {
      malloc_trim(0);
      Print({{"event", "trimmed"}});
    } else if (command == "status") {
      process.Status();
    } else if (absl::StartsWith(command, "wait ")) {
      process.Wait(absl::StripAsciiWhitespace(command.substr(5)));
    } else if (!command.empty()) {
      PrintError("error",
                 absl::InvalidArgumentError(absl::StrCat("unknown command '", command, "'")));
    }
  }
  return 0;
}

}  // namespace
}  // namespace frametree

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  return frametree::Main();
}
