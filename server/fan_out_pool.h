// FanOutPool: runs the parts of one fan-out (a commit's events written to the watch streams)
// on several threads at once, the caller's own thread among them. Used by the watch hub and by
// the transport baseline of the load generator, so both fan out alike.
#ifndef FRAMETREE_SERVER_FAN_OUT_POOL_H_
#define FRAMETREE_SERVER_FAN_OUT_POOL_H_

#include <functional>
#include <memory>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace frametree::server {

// Runs the parts of a fan-out on `threads` threads: the caller's and threads - 1 of its own.
class FanOutPool {
 public:
  explicit FanOutPool(int threads);
  ~FanOutPool();
  FanOutPool(const FanOutPool&) = delete;
  FanOutPool& operator=(const FanOutPool&) = delete;

  int threads() const { return static_cast<int>(workers_.size()) + 1; }
  // Calls run(i) for every i in [0, parts) (parts <= threads()), part 0 on the calling thread,
  // and returns when all have returned. One caller at a time.
  void Run(int parts, const std::function<void(int)>& run);

 private:
  struct Worker {
    Worker() : thread([this] { Loop(); }) {}
    void Loop();
    absl::Mutex mu;
    std::function<void()> task ABSL_GUARDED_BY(mu);
    bool stopping ABSL_GUARDED_BY(mu) = false;
    std::thread thread;  // last: starts once the rest is initialized
  };
  std::vector<std::unique_ptr<Worker>> workers_;
};

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_FAN_OUT_POOL_H_
