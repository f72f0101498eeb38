// The two ways frametree-load drives calls: a closed loop (a fixed number in flight) and an
// open loop (a fixed send rate), each measured over one window after a warm-up.
#ifndef FRAMETREE_BENCH_LOAD_LOOPS_H_
#define FRAMETREE_BENCH_LOAD_LOOPS_H_

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>

#include "bench/load/stats.h"

namespace frametree::load {

// The measured interval of a run, [begin, end) in steady nanoseconds.
struct Window {
  int64_t begin, end;
};
// The next run's window: --warmup from now, lasting --duration.
Window NextWindow();

// Starts one call; calls `done` exactly once when it completes.
using Issue = std::function<void(std::function<void(const grpc::Status&)>)>;

// Keeps `in_flight` calls outstanding until the recorder's window ends (closed loop).
class ClosedLoop {
 public:
  ClosedLoop(Issue issue, Recorder* recorder) : issue_(std::move(issue)), recorder_(recorder) {}
  void Start(int in_flight);
  void Wait();

 private:
  void Launch();
  Issue issue_;
  Recorder* recorder_;
  std::atomic<int> failures_{0};
  std::mutex mu_;
  std::condition_variable cv_;
  int live_ = 0;
};

// One closed-loop run of `issue` with `in_flight` calls outstanding.
json RunClosed(int in_flight, const Issue& issue, double items_per_call = 1);

// Issues calls at `rate`/s (open loop); latency counts from the scheduled send time, so a
// server that falls behind shows it. More than `max_outstanding` in flight: the call is skipped
// and counted.
json RunOpenLoop(double rate, const Issue& issue, int max_outstanding = 512,
                 double items_per_call = 1);

}  // namespace frametree::load

#endif  // FRAMETREE_BENCH_LOAD_LOOPS_H_
