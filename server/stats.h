// GetStats: calls and errors counted per method, and the reply that reports them with what the
// tree and the watch registry hold.
#ifndef FRAMETREE_SERVER_STATS_H_
#define FRAMETREE_SERVER_STATS_H_

#include <array>
#include <atomic>
#include <cstdint>

#include "absl/time/time.h"
#include "frametree/core/frame_tree.h"
#include "frametree/v1/frametree.pb.h"
#include "server/method.h"

namespace frametree::server {

// Finished calls and errors of every method, counted without a lock.
class MethodCounters {
 public:
  void Count(Method method, bool ok) {
    calls_[static_cast<int>(method)].fetch_add(1, std::memory_order_relaxed);
    if (!ok) errors_[static_cast<int>(method)].fetch_add(1, std::memory_order_relaxed);
  }
  int64_t calls(Method method) const {
    return calls_[static_cast<int>(method)].load(std::memory_order_relaxed);
  }
  int64_t errors(Method method) const {
    return errors_[static_cast<int>(method)].load(std::memory_order_relaxed);
  }

 private:
  std::array<std::atomic<int64_t>, static_cast<int>(Method::kCount)> calls_{};
  std::array<std::atomic<int64_t>, static_cast<int>(Method::kCount)> errors_{};
};

// The GetStats reply: the newest snapshot's revision, frames and samples, the retained
// revisions, `watchers` open streams, the server's start time and every method's counters.
void FillStats(const FrameTree& tree, int watchers, absl::Time start_time,
               const MethodCounters& counters, v1::GetStatsResponse* response);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_STATS_H_
