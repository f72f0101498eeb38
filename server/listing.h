// A listing: the frames under a root in one snapshot, in the order ListFrames pages and a
// WatchTree snapshot send them (parents before children: by depth, then by name), and the
// bounded cache that keeps the listings being paged, so that a page costs what it holds, not
// what the tree holds.
#ifndef FRAMETREE_SERVER_LISTING_H_
#define FRAMETREE_SERVER_LISTING_H_

#include <cstddef>
#include <cstdint>
#include <list>
#include <memory>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/functional/function_ref.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "frametree/core/frame_tree.h"
#include "server/auth.h"

namespace frametree::server {

// The most bytes one ListFrames reply or one WatchTree snapshot event holds (well under the
// 4 MiB every stock gRPC client accepts by default).
inline constexpr size_t kMaxPageBytes = 2 << 20;

struct Listing {
  std::shared_ptr<const Snapshot> snapshot;  // pinned while the listing lives
  std::string root;                          // "" = every frame
  std::vector<FrameId> order;                // ids in `snapshot`, parents first

  size_t bytes() const { return sizeof(*this) + root.size() + order.capacity() * sizeof(FrameId); }
};

// The listing of `root` in `snapshot`: NOT_FOUND (the core's) if the root does not exist.
// O(N log N) in the frames under the root.
absl::StatusOr<std::shared_ptr<const Listing>> MakeListing(std::shared_ptr<const Snapshot> snapshot,
                                                           absl::string_view root);

// Walks `listing.order` from `from`, offering every frame `caller` may read to `add`, which
// returns false when the frame does not fit (the walk then stops before it). Stops after
// `max_frames` were taken, or once it has looked at kMaxScan frames (a caller that may read few
// of them gets short pages rather than one page that reads the whole tree). Returns where the
// next walk starts: order.size() once the listing is done.
inline constexpr size_t kMaxScan = 100'000;
size_t WalkListing(const Listing& listing, const Caller& caller, size_t from, int max_frames,
                   absl::FunctionRef<bool(const FrameRecord&)> add);

// How many frames of the listing `caller` may read.
int64_t ReadableCount(const Listing& listing, const Caller& caller);

// The listings recently read, by (revision, root), shared by every ListFrames caller and
// WatchTree stream that reads the same one. Bounded: at most max_listings and max_bytes of
// orders (the least recently used go first), each dropped once idle for `idle`. A dropped
// listing's snapshot is released; a later page recomputes it from the retained revision.
class ListingCache {
 public:
  struct Limits {
    int max_listings = 32;
    size_t max_bytes = 64 << 20;  // of orders: 4 bytes a frame, 16M frames
    absl::Duration idle = absl::Seconds(60);
  };
  explicit ListingCache(Limits limits) : limits_(limits) {}
  ListingCache() : ListingCache(Limits{}) {}

  // The listing of (revision, root) if it is held (it then counts as used at `now`).
  std::shared_ptr<const Listing> Find(int64_t revision, absl::string_view root, absl::Time now);
  // Holds `listing` (used at `now`), dropping what the limits no longer allow.
  void Put(std::shared_ptr<const Listing> listing, absl::Time now);
  // Drops the listings idle since before now - idle.
  void DropIdle(absl::Time now);
  int size();

 private:
  struct Entry {
    std::shared_ptr<const Listing> listing;
    absl::Time used;
  };
  // `dropped` receives what was dropped, released once the lock is let go (the destructor
  // order: the vector is declared before the lock).
  void DropLocked(absl::Time now, std::vector<std::shared_ptr<const Listing>>* dropped)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const Limits limits_;
  absl::Mutex mu_;
  std::list<Entry> entries_ ABSL_GUARDED_BY(mu_);  // most recently used first
  size_t bytes_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_LISTING_H_
