// The durable-write baseline's log (Echo.Append with sync): group commit as frametree-server's
// write path does it for small writes, with none of its work. The call that finds no group being
// written leads: it writes the payloads queued meanwhile with one pwrite and one fdatasync,
// answers them, and goes on until the queue is empty.
#ifndef FRAMETREE_BENCH_LOAD_GROUP_LOG_H_
#define FRAMETREE_BENCH_LOAD_GROUP_LOG_H_

#include <grpcpp/grpcpp.h>
#include <sys/types.h>

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace frametree::load {

class GroupLog {
 public:
  // The file is a ring of this size, zero-filled and synced when made, so that a write changes
  // no file metadata (as SQLite's WAL, rewritten from its start after a checkpoint).
  static constexpr off_t kRingBytes = 16 << 20;

  // The log in a new file in `dir` (removed at once: only its descriptor is kept); nullptr,
  // with the reason on stderr, if it cannot be made.
  static std::unique_ptr<GroupLog> Open(const std::string& dir);
  // Runs after the server has shut down: no call leads any more.
  ~GroupLog();
  // Queues `payload`; `reactor` is finished once it is on disk (or the write failed).
  void Submit(const std::string& payload, grpc::ServerUnaryReactor* reactor);

 private:
  explicit GroupLog(int fd) : fd_(fd) {}
  struct Call {
    std::string payload;
    grpc::ServerUnaryReactor* reactor;
  };
  // Writes `bytes` at the ring's next offset (wrapping at its end), then fdatasyncs.
  grpc::Status Write(const std::string& bytes);

  const int fd_;
  std::mutex mu_;
  std::vector<Call> queue_;  // guarded by mu_
  bool leading_ = false;     // guarded by mu_
  // The leader's alone (one at a time, handed over under mu_).
  off_t offset_ = 0;
  int64_t groups_ = 0, calls_ = 0;
};

}  // namespace frametree::load

#endif  // FRAMETREE_BENCH_LOAD_GROUP_LOG_H_
