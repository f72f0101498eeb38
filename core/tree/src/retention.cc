// Retention: the last K snapshots stay readable, as long as those older than the newest pin at
// most retained_bytes; evicted ones nobody holds are reused.
#include <algorithm>
#include <atomic>
#include <memory>
#include <mutex>
#include <utility>
#include <variant>
#include <vector>

#include "frametree/core/frame_tree.h"
#include "internal/retained_bytes.h"
#include "internal/snapshot_data.h"

// Whether ThreadSanitizer instruments this build (GCC's macro, or Clang's feature test).
#if defined(__SANITIZE_THREAD__)
#define FRAMETREE_TREE_TSAN 1
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define FRAMETREE_TREE_TSAN 1
#endif
#endif
#ifndef FRAMETREE_TREE_TSAN
#define FRAMETREE_TREE_TSAN 0
#endif

namespace frametree {

std::size_t FrameTree::RetainedIndexLocked(int64_t revision) const {
  // Revisions are consecutive unless events were replayed at larger revisions (a replicated
  // store's numbering): then the snapshot in effect at `revision` is the last one <= it.
  const int64_t oldest = retained_.front()->revision();
  if (retained_.back()->revision() - oldest + 1 == static_cast<int64_t>(retained_.size())) {
    return static_cast<std::size_t>(revision - oldest);
  }
  auto it = std::upper_bound(
      retained_.begin(), retained_.end(), revision,
      [](int64_t r, const std::shared_ptr<const Snapshot>& s) { return r < s->revision(); });
  return static_cast<std::size_t>(it - retained_.begin()) - 1;
}

bool FrameTree::OverRetentionBoundLocked() const {
  if (retained_.size() > static_cast<std::size_t>(options_.retained_revisions)) return true;
  return options_.retained_bytes > 0 && retained_.size() > 1 &&
         RetainedBytesLocked() > static_cast<uint64_t>(options_.retained_bytes);
}

uint64_t FrameTree::RetainedBytesLocked() const {
  // The events of the oldest to the one before the newest, and what each revision after the
  // oldest replaced of the one before it (cumulative_bytes sums both, see SnapshotData).
  const tree_internal::SnapshotData& oldest = tree_internal::Data(*retained_.front());
  const tree_internal::SnapshotData& newest = tree_internal::Data(*retained_.back());
  return newest.cumulative_bytes - oldest.cumulative_bytes + oldest.event_bytes -
         newest.event_bytes;
}

int64_t FrameTree::retained_bytes() const {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int64_t>(RetainedBytesLocked());
}

void FrameTree::Publish(std::shared_ptr<Snapshot> next) {
  // Destroyed (or kept for reuse) outside the lock: one per publication, more only when a
  // Reset left more than K or a big revision went over the byte bound.
  std::shared_ptr<const Snapshot> dropped;
  const int64_t revision = next->revision();
  tree_internal::SnapshotData& data = tree_internal::Data(*next);
  data.event_bytes = next->event_ != nullptr ? tree_internal::EventBytes(*next->event_) : 0;
  data.cumulative_bytes = tree_internal::Data(*retained_.back()).cumulative_bytes +
                          data.event_bytes + data.replaced_bytes;
  bool waited_for;
  {
    std::lock_guard<std::mutex> lock(mu_);
    retained_.push_back(std::move(next));
    if (OverRetentionBoundLocked()) {
      dropped = std::move(retained_.front());
      retained_.pop_front();
    }
    published_revision_.store(revision, std::memory_order_release);
    // A waiter registers under mu_ before it checks the revision, so one that is not counted
    // here will see this revision before it waits.
    waited_for = waiters_ > 0;
  }
  if (waited_for) published_.notify_all();
  RecycleLocked(std::move(dropped));
  // (retained_ changes only under write_mu_, which the caller holds: read without mu_.)
  while (OverRetentionBoundLocked()) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      dropped = std::move(retained_.front());
      retained_.pop_front();
    }
    RecycleLocked(std::move(dropped));
  }
}

namespace {
// At most this many evicted snapshots (and events) are kept: one commit publishes one
// revision and evicts one, so a couple suffice; more would only hold memory.
constexpr std::size_t kMaxSpares = 2;
// A kept event's change list is kept (to be overwritten) only up to this many entries.
constexpr std::size_t kMaxKeptChanges = 256;
}  // namespace

namespace {
// Orders every access a former holder made to an object before the writer reuses it, once
// use_count() (a relaxed load) has read 1: libstdc++ drops a reference with an acq_rel
// read-modify-write, so an acquire fence after that load synchronizes with the last holder's
// release. ThreadSanitizer does not model fences: under it, the same edge is made by copying
// the pointer once (an acq_rel increment and decrement that read from that release).
template <typename T>
inline void AcquireSoleOwnership(const std::shared_ptr<T>& p) {
#if defined(FRAMETREE_TREE_PLANTED_RACE)
  // Test builds only (FRAMETREE_TSAN_PLANTED_RACE): the acquire left out, a race the
  // ThreadSanitizer suite must report.
  (void)p;
#elif FRAMETREE_TREE_TSAN
  { std::shared_ptr<T> acquire = p; }
#else
  (void)p;
  std::atomic_thread_fence(std::memory_order_acquire);
#endif
}
}  // namespace

void FrameTree::RecycleLocked(std::shared_ptr<const Snapshot> evicted) {
  // use_count() == 1: `evicted` is the only reference, and none can appear (the tree hands
  // out no weak_ptr, and every holder's copy is gone).
  if (evicted == nullptr || evicted.use_count() != 1 || spare_snapshots_.size() >= kMaxSpares) {
    return;
  }
  AcquireSoleOwnership(evicted);
  std::shared_ptr<Snapshot> snap = std::const_pointer_cast<Snapshot>(std::move(evicted));
  std::shared_ptr<const ChangeEvent> event = std::move(snap->event_);
  snap->event_ = nullptr;
  const uint64_t filled_by = snap->event_sample_serial_;
  snap->event_sample_serial_ = 0;
  // The node table and names are kept when they are the newest revision's (the common case
  // while commits take the fast path, which shares them): reusing the spare for the next such
  // commit then assigns the same pointers, with no reference counting. Otherwise they are
  // released now, so a spare never holds what the newest revision does not.
  const Snapshot& newest = *retained_.back();
  if (!tree_internal::Data(*snap).nodes.SharesWith(tree_internal::Data(newest).nodes) ||
      tree_internal::Data(*snap).names != tree_internal::Data(newest).names) {
    tree_internal::Data(*snap).nodes = tree_internal::NodeTable();
    tree_internal::Data(*snap).names = nullptr;
    tree_internal::Data(*snap).ttl_frames = nullptr;
  }
  spare_snapshots_.push_back(std::move(snap));
  ++recycled_snapshots_;
  if (event == nullptr || event.use_count() != 1 || spare_events_.size() >= kMaxSpares) return;
  AcquireSoleOwnership(event);
  std::shared_ptr<ChangeEvent> e = std::const_pointer_cast<ChangeEvent>(std::move(event));
  // The batch is kept when it is one operation with at most one pose (what CommitSample
  // writes into, in place); a larger one is the caller's operations, freed now rather than
  // held by the spare.
  const bool small_batch =
      e->batch.ops.size() == 1 && (!std::holds_alternative<PutFrame>(e->batch.ops[0]) ||
                                   std::get<PutFrame>(e->batch.ops[0]).poses.size() <= 1);
  if (!small_batch) e->batch = WriteBatch();
  if (e->changes.size() > kMaxKeptChanges) std::vector<FrameChange>().swap(e->changes);
  spare_events_.emplace_back(std::move(e), filled_by);
  ++recycled_events_;
}

void FrameTree::ReleaseSpareTablesLocked() {
  for (std::shared_ptr<Snapshot>& s : spare_snapshots_) {
    tree_internal::Data(*s).nodes = tree_internal::NodeTable();
    tree_internal::Data(*s).names = nullptr;
    tree_internal::Data(*s).ttl_frames = nullptr;
  }
}

std::shared_ptr<ChangeEvent> FrameTree::NewEventLocked(uint64_t* filled_by) {
  if (spare_events_.empty()) {
    if (filled_by != nullptr) *filled_by = 0;
    return std::make_shared<ChangeEvent>();
  }
  std::shared_ptr<ChangeEvent> e = std::move(spare_events_.back().first);
  if (filled_by != nullptr) *filled_by = spare_events_.back().second;
  spare_events_.pop_back();
  return e;
}

}  // namespace frametree
