// Gives memory freed after a burst back to the system. A flood of streams (opened and reset
// at once, the "rapid reset" pattern) makes gRPC allocate tens of KiB per stream while it
// catches up; glibc's malloc then keeps the freed pages (about 2 GiB after 150,000 streams,
// still held minutes later). A thread checks the resident size every second and, while it is
// more than `threshold` above the least size seen after a trim, calls malloc_trim(0) (backing
// off while trims free little).
#ifndef FRAMETREE_SERVER_MEMORY_TRIM_H_
#define FRAMETREE_SERVER_MEMORY_TRIM_H_

#include <cstdint>
#include <thread>

#include "absl/synchronization/notification.h"
#include "absl/time/time.h"

namespace frametree::server {

// The process's resident set size in bytes (/proc/self/statm), 0 if unknown.
int64_t ResidentBytes();

class MemoryTrimmer {
 public:
  explicit MemoryTrimmer(int64_t threshold_bytes = int64_t{32} << 20,
                         absl::Duration interval = absl::Seconds(1));
  ~MemoryTrimmer();

 private:
  absl::Notification stop_;
  std::thread thread_;
};

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_MEMORY_TRIM_H_
