#include "bench/load/server_process.h"

#include <fcntl.h>
#include <grpcpp/grpcpp.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>
#include <thread>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "bench/load/clock.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace frametree::load {
namespace {

// "VmRSS:   123456 kB" -> bytes.
bool ParseKb(absl::string_view line, absl::string_view key, int64_t* bytes) {
  if (!absl::StartsWith(line, key)) return false;
  line.remove_prefix(key.size());
  while (!line.empty() && (line.front() == ' ' || line.front() == '\t')) line.remove_prefix(1);
  const size_t end = line.find(' ');
  int64_t kb = 0;
  if (!absl::SimpleAtoi(line.substr(0, end), &kb)) return false;
  *bytes = kb * 1024;
  return true;
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

absl::StatusOr<Memory> ReadMemory(pid_t pid) {
  std::ifstream in(absl::StrCat("/proc/", pid, "/status"));
  if (!in) return absl::NotFoundError(absl::StrCat("no process ", pid));
  Memory m;
  bool rss = false, hwm = false;
  for (std::string line; std::getline(in, line);) {
    rss = rss || ParseKb(line, "VmRSS:", &m.rss_bytes);
    hwm = hwm || ParseKb(line, "VmHWM:", &m.hwm_bytes);
  }
  if (!rss || !hwm) return absl::NotFoundError(absl::StrCat("process ", pid, " has no VmRSS"));
  return m;
}

ServerProcess::~ServerProcess() {
  if (pid_ > 0 && !Exited()) {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
}

absl::Status ServerProcess::Start(const std::string& binary, const std::vector<std::string>& args,
                                  const std::string& log_path) {
  log_path_ = log_path;
  const int log = open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (log < 0) return absl::InternalError(absl::StrCat("cannot open ", log_path));
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_adddup2(&actions, log, 1);
  posix_spawn_file_actions_adddup2(&actions, log, 2);
  std::vector<std::string> full = {binary};
  full.insert(full.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : full) argv.push_back(a.data());
  argv.push_back(nullptr);
  port_ = 0;
  started_ns_ = NowNs();
  const int rc = posix_spawn(&pid_, binary.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  close(log);
  if (rc != 0) {
    pid_ = -1;
    return absl::InternalError(absl::StrCat("cannot start ", binary, ": ", std::strerror(rc)));
  }
  return absl::OkStatus();
}

int ServerProcess::PortFromLog() const {
  const std::string log = ReadFile(log_path_);
  const size_t at = log.rfind("(port ");
  if (at == std::string::npos) return 0;
  const size_t end = log.find(')', at);
  int port = 0;
  if (end == std::string::npos || !absl::SimpleAtoi(log.substr(at + 6, end - at - 6), &port)) {
    return 0;
  }
  return port;
}

bool ServerProcess::Exited() {
  if (pid_ <= 0) return true;
  if (waitpid(pid_, &exit_status_, WNOHANG) == pid_) {
    pid_ = -1;
    return true;
  }
  return false;
}

absl::Status ServerProcess::WaitServing(int port, absl::Duration timeout) {
  const int64_t deadline = started_ns_ + absl::ToInt64Nanoseconds(timeout);
  auto too_late = [&](absl::string_view what) {
    return absl::DeadlineExceededError(absl::StrCat("frametree-server not ", what, " within ",
                                                    absl::FormatDuration(timeout),
                                                    " of its start; log: ", LogTail()));
  };
  auto exited = [&] {
    return absl::UnavailableError(absl::StrCat("frametree-server exited; log: ", LogTail()));
  };
  // A port picked by the server (port 0) is known once its log names it.
  while (port == 0) {
    port = PortFromLog();
    if (port != 0) break;
    if (Exited()) return exited();
    if (NowNs() > deadline) return too_late("listening");
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  port_ = port;
  // Short reconnect backoff: a restarting server refuses connections until it listens, and
  // gRPC's default backoff (1 s, growing) would add up to seconds to the measured time.
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 5);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 20);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 1000);  // the least time a connect attempt gets
  args.SetInt("frametree.bench.health", 1);              // a connection of its own
  auto channel = grpc::CreateCustomChannel(absl::StrCat("127.0.0.1:", port),
                                           grpc::InsecureChannelCredentials(), args);
  auto stub = grpc::health::v1::Health::NewStub(channel);
  while (true) {
    if (Exited()) return exited();
    if (NowNs() > deadline) return too_late("SERVING");
    grpc::ClientContext context;
    context.set_wait_for_ready(true);
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(50));
    grpc::health::v1::HealthCheckRequest request;
    grpc::health::v1::HealthCheckResponse response;
    const grpc::Status s = stub->Check(&context, request, &response);
    if (s.ok() && response.status() == grpc::health::v1::HealthCheckResponse::SERVING) {
      return absl::OkStatus();
    }
    // Answered, but not SERVING yet (or refused at once): poll again shortly.
    if (s.error_code() != grpc::StatusCode::DEADLINE_EXCEEDED) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  }
}

absl::Status ServerProcess::Stop(absl::Duration timeout) {
  if (Exited()) return absl::UnavailableError("frametree-server had already exited");
  kill(pid_, SIGTERM);
  const int64_t deadline = NowNs() + absl::ToInt64Nanoseconds(timeout);
  while (!Exited()) {
    if (NowNs() > deadline) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
      pid_ = -1;
      return absl::DeadlineExceededError(absl::StrCat("frametree-server did not exit within ",
                                                      absl::FormatDuration(timeout),
                                                      " of SIGTERM (killed)"));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  if (!WIFEXITED(exit_status_) || WEXITSTATUS(exit_status_) != 0) {
    return absl::InternalError(
        absl::StrCat("frametree-server did not exit cleanly on SIGTERM (wait status ", exit_status_,
                     "); log: ", LogTail()));
  }
  return absl::OkStatus();
}

std::string ServerProcess::LogTail() const {
  const std::string log = ReadFile(log_path_);
  return log.size() > 600 ? log.substr(log.size() - 600) : log;
}

}  // namespace frametree::load
