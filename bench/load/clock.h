// The clocks of frametree-load: steady nanoseconds for every interval, wall nanoseconds only to
// compare with a server's commit time.
#ifndef FRAMETREE_BENCH_LOAD_CLOCK_H_
#define FRAMETREE_BENCH_LOAD_CLOCK_H_

#include <chrono>
#include <cstdint>
#include <thread>

namespace frametree::load {

using Clock = std::chrono::steady_clock;

inline int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}
inline int64_t WallNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}
inline void SleepUntilNs(int64_t t) {
  std::this_thread::sleep_until(Clock::time_point(std::chrono::nanoseconds(t)));
}

}  // namespace frametree::load

#endif  // FRAMETREE_BENCH_LOAD_CLOCK_H_
