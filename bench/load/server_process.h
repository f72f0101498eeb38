// A frametree-server run as a child process by the scale workload: started with its log in a
// file, waited on until its health service answers SERVING, measured through /proc, stopped
// with SIGTERM. Every wait is bounded.
#ifndef FRAMETREE_BENCH_LOAD_SERVER_PROCESS_H_
#define FRAMETREE_BENCH_LOAD_SERVER_PROCESS_H_

#include <sys/types.h>

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"

namespace frametree::load {

// Resident memory of a process (/proc/PID/status), in bytes.
struct Memory {
  int64_t rss_bytes = 0;  // VmRSS: resident now
  int64_t hwm_bytes = 0;  // VmHWM: the most ever resident
};

// The process's memory; NOT_FOUND once it has gone.
absl::StatusOr<Memory> ReadMemory(pid_t pid);

class ServerProcess {
 public:
  ServerProcess() = default;
  ~ServerProcess();  // kills (SIGKILL) a server still running
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  // Starts `binary` with `args`, stdout and stderr appended to `log_path`. Port 0 in the
  // --listen address: Start reads the port the server prints once it listens.
  absl::Status Start(const std::string& binary, const std::vector<std::string>& args,
                     const std::string& log_path);
  // Waits until the log names the port (only for --listen=...:0) and the health service (the
  // server, "") answers SERVING; fails if the server exits or `timeout` passes first.
  absl::Status WaitServing(int port, absl::Duration timeout);
  // SIGTERM, then waits for the exit; an error unless it exits 0 within `timeout` (after which
  // it is killed).
  absl::Status Stop(absl::Duration timeout);

  pid_t pid() const { return pid_; }
  int port() const { return port_; }
  // When Start spawned the process (steady clock, ns).
  int64_t started_ns() const { return started_ns_; }
  // The end of the server's log (for error messages).
  std::string LogTail() const;

 private:
  // The port of "(port N)" in the log, or 0 if not printed yet.
  int PortFromLog() const;
  // True when the process has exited (it is reaped).
  bool Exited();

  pid_t pid_ = -1;
  int exit_status_ = 0;  // waitpid's, once exited
  int port_ = 0;
  int64_t started_ns_ = 0;
  std::string log_path_;
};

}  // namespace frametree::load

#endif  // FRAMETREE_BENCH_LOAD_SERVER_PROCESS_H_
