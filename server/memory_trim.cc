#include "server/memory_trim.h"

#include <malloc.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>

namespace frametree::server {

int64_t ResidentBytes() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (f == nullptr) return 0;
  long long size = 0, resident = 0;
  const int n = std::fscanf(f, "%lld %lld", &size, &resident);
  std::fclose(f);
  return n == 2 ? resident * static_cast<int64_t>(sysconf(_SC_PAGESIZE)) : 0;
}

MemoryTrimmer::MemoryTrimmer(int64_t threshold_bytes, absl::Duration interval)
    : thread_([this, threshold_bytes, interval] {
        // `floor`: the least resident size seen after a trim. While the size stays above it by
        // more than the threshold, trim again; a trim that frees little (the memory is in use)
        // doubles the wait, up to 64 intervals, so that a server that grew for real is not
        // trimmed every second.
        int64_t floor = ResidentBytes();
        absl::Duration wait = interval;
        while (!stop_.WaitForNotificationWithTimeout(wait)) {
          const int64_t before = ResidentBytes();
          if (before <= floor + threshold_bytes) {
            wait = interval;
            continue;
          }
          malloc_trim(0);
          const int64_t after = ResidentBytes();
          floor = std::min(floor, after);
          wait = before - after > threshold_bytes ? interval : std::min(wait * 2, interval * 64);
        }
      }) {}

MemoryTrimmer::~MemoryTrimmer() {
  stop_.Notify();
  thread_.join();
}

}  // namespace frametree::server
