// The frame tree: a named forest of frames with stamped history, atomic write batches,
// revisions, immutable snapshots, lookups at any time and a change feed. No I/O, no logging;
// errors are absl::Status. The rules are written down in docs/semantics.md.
//
//   FrameTree tree(options);
//   WriteBatch batch;
//   batch.ops.push_back(PutFrame{.name = "base", .parent = "world", ...});
//   absl::StatusOr<std::shared_ptr<const ChangeEvent>> event = tree.Commit(std::move(batch));
//   std::shared_ptr<const Snapshot> snap = tree.snapshot();
//   absl::StatusOr<LookupResult> X_WB = snap->Lookup("world", "base", LookupTime::Latest());
#ifndef FRAMETREE_CORE_FRAME_TREE_H_
#define FRAMETREE_CORE_FRAME_TREE_H_

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "frametree/core/error_detail.h"
#include "frametree/core/frame_tree_types.h"

namespace frametree {

// Implementation types (src/internal/, not installed).
namespace tree_internal {
struct FrameInfo;
struct FrameNode;
class SampleRef;
struct SnapshotData;
}  // namespace tree_internal
class TreeWriter;

// One immutable revision of the tree. Thread-safe: every method is const and never blocks.
class Snapshot {
 public:
  int64_t revision() const { return revision_; }
  TimeNs commit_time_ns() const { return commit_time_ns_; }
  // The event that produced this revision (nullptr for revision 0, the empty tree).
  const std::shared_ptr<const ChangeEvent>& event() const { return event_; }
  int32_t frame_count() const { return frame_count_; }

  // The id of a frame in this snapshot (kNoFrame if absent). Ids are stable while a frame
  // exists; a deleted frame's id may be reused by a later frame.
  FrameId Find(absl::string_view name) const;
  bool Contains(absl::string_view name) const { return Find(name) != kNoFrame; }

  // NOT_FOUND for an unknown frame.
  absl::StatusOr<FrameRecord> GetFrame(absl::string_view name, bool with_samples = true) const;
  // The newest sample of a frame without copying its history (a static frame's pose, at
  // stamp 0); nullopt for an unknown frame or a dynamic one with no sample.
  std::optional<Sample> NewestSample(absl::string_view name) const;
  // A dynamic frame's history without copying it: how many samples, the oldest and newest
  // stamps (0, 0, 0 when it has none); nullopt for an unknown or static frame.
  struct HistoryExtent {
    int64_t count = 0;
    TimeNs oldest_ns = 0;
    TimeNs newest_ns = 0;
  };
  std::optional<HistoryExtent> Extent(absl::string_view name) const;
  // Every frame, sorted by name; with `subtree_root` set, only that frame and its descendants
  // (NOT_FOUND if it does not exist).
  absl::StatusOr<std::vector<FrameRecord>> ListFrames(absl::string_view subtree_root = "",
                                                      bool with_samples = false) const;

  // X_TS (target T, source S) through the nearest common ancestor. Errors: NOT_FOUND (unknown
  // frame), FAILED_PRECONDITION (different trees, naming both roots), OUT_OF_RANGE (a dynamic
  // edge on the path has no sample at the time asked, naming the edge, before/after and its
  // range). `detail`, when given, receives the structured part of an OUT_OF_RANGE error: the
  // edges, the time and the first edge's range.
  absl::StatusOr<LookupResult> Lookup(absl::string_view target, absl::string_view source,
                                      LookupTime time = LookupTime::Latest(),
                                      LookupOptions options = {},
                                      ErrorDetail* detail = nullptr) const;
  absl::StatusOr<LookupResult> Lookup(FrameId target, FrameId source,
                                      LookupTime time = LookupTime::Latest(),
                                      LookupOptions options = {},
                                      ErrorDetail* detail = nullptr) const;
  // tf2's advanced form: X_T(t₁)S(t₂) = X_TF(t₁) · X_FS(t₂) through the fixed frame F.
  absl::StatusOr<LookupResult> LookupTimeTravel(absl::string_view target, LookupTime target_time,
                                                absl::string_view source, LookupTime source_time,
                                                absl::string_view fixed, LookupOptions options = {},
                                                ErrorDetail* detail = nullptr) const;

  // The edges (child frame ids) on the path between target and source, in walk order: from
  // the source up to the nearest common ancestor, then from the target up to it.
  absl::StatusOr<std::vector<FrameId>> PathEdges(absl::string_view target,
                                                 absl::string_view source) const;
  // The last revision that changed frame `id` (0 if it does not exist).
  int64_t ModifiedRevision(FrameId id) const;
  // The frame's name (precondition: a valid id of this snapshot).
  const std::string& Name(FrameId id) const;

  // Approximate heap bytes owned by this snapshot alone if it were the only one (samples,
  // nodes, names), for memory accounting in benchmarks and tests.
  std::size_t ApproximateBytes() const;

 private:
  friend class FrameTree;
  friend class TreeWriter;
  friend struct tree_internal::SnapshotData;
  // Only the tree makes snapshots (each one a tree_internal::SnapshotData, which holds the
  // node table and the names); the key lets std::make_shared call the constructor.
  class Key {
    friend struct tree_internal::SnapshotData;
    Key() = default;
  };

 public:
  explicit Snapshot(Key) {}

 private:
  // The lookup walk without allocation; false when the slow path must answer (an error, a
  // path to report, or LATEST_COMMON).
  bool ComposeFast(FrameId target, FrameId source, const LookupTime& time,
                   Interpolation interpolation, LookupResult* result) const;
  absl::StatusOr<LookupResult> LookupResolved(FrameId target, FrameId source, LookupTime time,
                                              const LookupOptions& options,
                                              ErrorDetail* detail) const;
  absl::Status NotFound(absl::string_view name, absl::string_view role) const;
  // This snapshot's node table and names (defined in internal/snapshot_data.h).
  const tree_internal::SnapshotData& data() const;

  int64_t revision_ = 0;
  TimeNs commit_time_ns_ = 0;
  int32_t frame_count_ = 0;
  std::shared_ptr<const ChangeEvent> event_;
  // The PreparedSample (its serial) whose frame, parent and authority event_'s strings hold,
  // written by CommitSample's in-place path; 0 when unknown.
  uint64_t event_sample_serial_ = 0;
};

// The default byte bound of retained revisions (FrameTreeOptions::retained_bytes): 16 MiB.
inline constexpr int64_t kDefaultRetainedBytes = int64_t{16} << 20;

struct FrameTreeOptions {
  // History limits of dynamic frames that do not set their own.
  HistoryLimits default_history;
  // How many revisions (snapshots and change events) stay readable, >= 1.
  int32_t retained_revisions = 64;
  // How many bytes the retained revisions older than the newest may pin: their change events
  // and what later revisions replaced of them (nodes, names, sample buffers). Past it the
  // oldest are dropped, whatever retained_revisions allows; the newest is always kept. 0: no
  // byte bound. (A bulk load's revisions each pin a copy of much of the tree; small writes pin
  // a few KiB each.)
  int64_t retained_bytes = kDefaultRetainedBytes;
  // The commit time (ns since the epoch) for unstamped poses and the TTL clock. Default: the
  // system clock.
  std::function<TimeNs()> clock;
  // The authority recorded on TTL expiry events.
  std::string expiry_authority = "frametree/ttl";
};

class FrameTree;

// A one-sample write prepared once and committed many times with a new pose: the hot path of a
// publisher that sends one dynamic frame's pose at a time (tf2's setTransform with a prepared
// message). FrameTree::CommitSample(prepared, pose) commits exactly the batch ToBatch(pose),
//   {ops = {PutFrame{frame, parent, kDynamic, {pose}}}, authority = authority},
// with everything Commit does for it (validation, errors, the new revision, its snapshot and
// change event), but builds no WriteBatch: when the sample only extends an existing dynamic
// frame with that parent and authority (stamp newer than its newest, room in its buffer) it is
// appended in place and the event is written into reused storage; anything else (a new frame,
// a late sample, a correction, another parent or authority, a full buffer) is committed as
// ToBatch(pose) by the general writer. It caches the frame's id in the tree it was last
// committed to (checked on every use, so frames deleted and re-created are found again).
// Not thread-safe itself: one per writing thread, like a prepared message.
class PreparedSample {
 public:
  PreparedSample(std::string frame, std::string parent, std::string authority = "")
      : frame_(std::move(frame)),
        parent_(std::move(parent)),
        authority_(std::move(authority)),
        serial_(NextSerial()) {}
  PreparedSample(const PreparedSample&) = default;
  PreparedSample& operator=(const PreparedSample&) = default;
  // A moved-from PreparedSample is valid but unspecified (use it only to assign to it).
  PreparedSample(PreparedSample&& o) noexcept
      : frame_(std::move(o.frame_)),
        parent_(std::move(o.parent_)),
        authority_(std::move(o.authority_)),
        serial_(o.serial_),
        tree_(o.tree_),
        id_(o.id_),
        parent_id_(o.parent_id_),
        info_(std::move(o.info_)),
        parent_info_(std::move(o.parent_info_)) {
    o.Forget();
  }
  PreparedSample& operator=(PreparedSample&& o) noexcept {
    if (this != &o) {
      frame_ = std::move(o.frame_);
      parent_ = std::move(o.parent_);
      authority_ = std::move(o.authority_);
      serial_ = o.serial_;
      tree_ = o.tree_;
      id_ = o.id_;
      parent_id_ = o.parent_id_;
      info_ = std::move(o.info_);
      parent_info_ = std::move(o.parent_info_);
      o.Forget();
    }
    return *this;
  }

  const std::string& frame() const { return frame_; }
  const std::string& parent() const { return parent_; }
  const std::string& authority() const { return authority_; }
  // The batch CommitSample(*this, pose) commits (and records in its change event).
  WriteBatch ToBatch(const PoseInput& pose) const;

 private:
  friend class FrameTree;
  // A process-wide unique number, shared only by copies (which hold the same strings): a
  // change event the tree filled from it needs no string compared when it is reused for it.
  static uint64_t NextSerial();
  void Forget() {
    serial_ = NextSerial();
    tree_ = nullptr;
    id_ = kNoFrame;
    info_.reset();
    parent_info_.reset();
  }

  std::string frame_;
  std::string parent_;  // "" = a root
  std::string authority_;
  uint64_t serial_;
  // What the last full check found in tree_: the frame's id, its parent's id and both frames'
  // (immutable, shared) settings. Held, so no other settings object can take their address:
  // while the frame's node still points to `info_` and its parent's to `parent_info_`, the
  // frame has this name, authority and parent, with no string compared.
  const FrameTree* tree_ = nullptr;
  FrameId id_ = kNoFrame;
  FrameId parent_id_ = kNoFrame;
  std::shared_ptr<const tree_internal::FrameInfo> info_;
  std::shared_ptr<const tree_internal::FrameInfo> parent_info_;
};

// The mutable owner of the snapshots. Commit, ExpireStale and Replay are serialised among
// themselves; reads (snapshot(), SnapshotAt, ChangesSince) only copy a pointer under a short
// lock and never wait for a commit in progress.
class FrameTree {
 public:
  explicit FrameTree(FrameTreeOptions options = {});
  ~FrameTree();
  FrameTree(const FrameTree&) = delete;
  FrameTree& operator=(const FrameTree&) = delete;

  // Applies `batch` atomically as the next revision and returns its event. Errors leave the
  // tree unchanged: INVALID_ARGUMENT (bad name, empty batch, static frame without exactly one
  // pose, TTL on a static frame, ...), NOT_FOUND (unknown frame or parent),
  // FAILED_PRECONDITION (cycle or self-parenting, delete with children without `recursive`,
  // move of a dynamic frame with no sample), OUT_OF_RANGE (sample older than the window),
  // ABORTED (expected_revision mismatch). An operation's error is also filled into `*detail`,
  // when given: the operation, its pose and field, the reason and the frame it is about.
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> Commit(WriteBatch batch,
                                                            ErrorDetail* detail = nullptr);
  // Commits prepared.ToBatch(pose) as the next revision (see PreparedSample) and returns that
  // revision; its event is SnapshotAt(revision)->event() and in ChangesSince. The errors are
  // Commit's for that batch (e.g. NOT_FOUND for an unknown parent, OUT_OF_RANGE for a stamp
  // older than the window, FAILED_PRECONDITION while revisions are staged), with its `detail`.
  absl::StatusOr<int64_t> CommitSample(PreparedSample& prepared, const PoseInput& pose,
                                       ErrorDetail* detail = nullptr);
  // Deletes every dynamic frame with a TTL whose last pose arrived at or before now - ttl,
  // with its subtree, as one revision (source kExpiry). Returns nullptr (and commits nothing)
  // when nothing expired.
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> ExpireStale(TimeNs now_ns);
  // Two-phase commit, for a durable store. Stage() applies `batch` on top of the newest staged
  // revision (or the published one when none is staged) without publishing it: readers do not
  // see it. PublishStaged() publishes every staged revision, in order; DiscardStaged() forgets
  // them, leaving the tree as it was before the first Stage(). Commit() is Stage() followed by
  // PublishStaged(). Errors of Stage() are those of Commit() (with the same `detail`) and stage
  // nothing.
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> Stage(WriteBatch batch,
                                                           ErrorDetail* detail = nullptr);
  // ExpireStale's staged form: nullptr (nothing staged) when nothing expired.
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> StageExpiry(TimeNs now_ns);
  // The snapshot after the newest staged revision, or the newest published one. Read it before
  // DiscardStaged(): a staged snapshot shares the samples its revision appended in place, which
  // the discard forgets, so afterwards it no longer shows them.
  std::shared_ptr<const Snapshot> staged_snapshot() const;
  void PublishStaged();
  void DiscardStaged();
  // Re-applies a persisted event (precondition for success: event.revision == revision() + 1,
  // or any event.revision > revision() with `allow_gap`) with its recorded commit time,
  // ignoring expected_revision. FAILED_PRECONDITION on a gap (without allow_gap) or an old
  // revision. Gaps come from a replicated store whose revisions are not consecutive (etcd's):
  // SnapshotAt(r) then answers the last snapshot at or before r, and ChangesSince skips the
  // numbers no event has.
  absl::Status Replay(const ChangeEvent& event, bool allow_gap = false);
  // Replays a recorded one-sample revision: exactly Replay of the event {revision,
  // commit_time_ns, authority = prepared.authority(), batch = prepared.ToBatch(pose)} (an
  // unstamped pose at commit_time_ns), with Replay's preconditions and errors, but appended in
  // place, with no batch built, when CommitSample would be: the hot path of a copy that follows
  // another tree's revisions (a mirror).
  absl::Status ReplaySample(PreparedSample& prepared, const PoseInput& pose, int64_t revision,
                            TimeNs commit_time_ns, bool allow_gap = false);
  // Replaces the whole tree in place by Restore's result (a replica reloading its store):
  // older revisions are no longer readable; watchers behind `revision` get OUT_OF_RANGE from
  // ChangesSince. FAILED_PRECONDITION while revisions are staged.
  absl::Status Reset(int64_t revision, TimeNs commit_time_ns,
                     const std::vector<FrameRecord>& frames);
  // A tree whose current revision is `revision`, holding `frames` (any order; parents are
  // resolved by name). Older revisions are not readable. INVALID_ARGUMENT / NOT_FOUND /
  // FAILED_PRECONDITION for inconsistent records.
  static absl::StatusOr<std::unique_ptr<FrameTree>> Restore(FrameTreeOptions options,
                                                            int64_t revision, TimeNs commit_time_ns,
                                                            const std::vector<FrameRecord>& frames);

  // The newest snapshot.
  std::shared_ptr<const Snapshot> snapshot() const;
  // A retained snapshot; OUT_OF_RANGE if compacted (older than the last K) or not committed.
  absl::StatusOr<std::shared_ptr<const Snapshot>> SnapshotAt(int64_t revision) const;
  int64_t revision() const { return published_revision_.load(std::memory_order_acquire); }
  int64_t oldest_retained_revision() const;
  // How many snapshots are retained (at most K). Not newest - oldest + 1 where revisions have
  // gaps (Replay with allow_gap, e.g. a replica's etcd revisions).
  int64_t retained_count() const;
  // The bytes the retained revisions older than the newest pin (at most retained_bytes, when
  // set): the estimate the byte bound drops them by.
  int64_t retained_bytes() const;

  // The events of revisions after `after_revision`, in order, with no gap (empty if none).
  // OUT_OF_RANGE if some of them were compacted or after_revision is in the future.
  absl::StatusOr<std::vector<std::shared_ptr<const ChangeEvent>>> ChangesSince(
      int64_t after_revision) const;
  // Blocks until revision() > after_revision or the deadline passes; returns revision().
  int64_t AwaitRevisionAfter(int64_t after_revision, absl::Time deadline) const;

  const FrameTreeOptions& options() const { return options_; }
  // How many revisions were staged by the fast path (batches that only append samples to
  // existing dynamic frames, sharing every node with the revision before), for tests and
  // benchmarks.
  int64_t fast_path_revisions() const {
    std::lock_guard<std::mutex> write_lock(write_mu_);
    return fast_path_revisions_;
  }
  // How many snapshots and change events that fell out of the retention window were reused
  // for later revisions (kept only when nobody else held them), for tests and benchmarks.
  int64_t recycled_snapshots() const {
    std::lock_guard<std::mutex> write_lock(write_mu_);
    return recycled_snapshots_;
  }
  int64_t recycled_events() const {
    std::lock_guard<std::mutex> write_lock(write_mu_);
    return recycled_events_;
  }

 private:
  friend class SnapshotReader;
  // Require write_mu_.
  void Publish(std::shared_ptr<Snapshot> next);
  // Require mu_ or write_mu_: whether the oldest retained revision must go (more than K, or
  // over the byte bound with more than one), and the bytes the bound counts.
  bool OverRetentionBoundLocked() const;
  uint64_t RetainedBytesLocked() const;
  // Keeps an evicted snapshot (and its event) for reuse when no one else holds it, else lets
  // it go; NewEventLocked takes a kept event (its fields to be overwritten) or makes one.
  void RecycleLocked(std::shared_ptr<const Snapshot> evicted);
  // `filled_by`, when given, is set to the event's PreparedSample serial (0 if none; see
  // Snapshot::event_sample_serial_).
  std::shared_ptr<ChangeEvent> NewEventLocked(uint64_t* filled_by = nullptr);
  // CommitSample's check of the frame `prepared` writes to (refreshing its cache): the node
  // when the sample can be appended in place at `revision` but for the stamp and room checks,
  // else nullptr.
  const tree_internal::FrameNode* SampleTargetLocked(const Snapshot& base,
                                                     PreparedSample& prepared) const;
  // The in-place path of CommitSample and ReplaySample: prepared.ToBatch(pose) published as
  // `revision` at `now` on top of `base` (the newest, nothing staged) when the sample only
  // extends its frame; false (nothing done) otherwise.
  bool AppendSampleLocked(const Snapshot& base, PreparedSample& prepared, const PoseInput& pose,
                          int64_t revision, TimeNs now);
  // Replay's preconditions (nothing staged; `revision` next, or later with allow_gap) and its
  // general path.
  absl::Status CheckReplayLocked(int64_t revision, bool allow_gap) const;
  absl::Status ReplayLocked(const ChangeEvent& recorded);
  // Drops the node tables and names the spare snapshots hold (when the newest ones change).
  void ReleaseSpareTablesLocked();
  // `undoable`: log in-place appends so that DiscardStaged can undo them (Stage, not Commit).
  // `clock_read`: the commit time already read from the clock by the caller (CommitSample), so
  // that one commit reads the clock once, as Commit does.
  // `detail`: Commit's.
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> StageLocked(
      WriteBatch&& batch, bool undoable, std::optional<TimeNs> clock_read = std::nullopt,
      ErrorDetail* detail = nullptr);
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> StageExpiryLocked(TimeNs now_ns);
  void PublishStagedLocked();
  std::shared_ptr<const Snapshot> StagedBaseLocked() const;
  // Requires mu_: the index in retained_ of the snapshot in effect at `revision` (which must be
  // within the retained range).
  std::size_t RetainedIndexLocked(int64_t revision) const;

  // std::mutex rather than absl::Mutex: ThreadSanitizer understands it with an uninstrumented
  // system Abseil.
  FrameTreeOptions options_;
  mutable std::mutex write_mu_;    // serialises writers
  std::vector<FrameId> free_ids_;  // guarded by write_mu_
  // Staged, unpublished revisions, oldest first, and free_ids_ as it was before the first.
  std::vector<std::shared_ptr<Snapshot>> staged_;  // guarded by write_mu_
  std::vector<FrameId> free_ids_before_staging_;   // guarded by write_mu_
  // In-place appends of the staged revisions to shared sample buffers, with each buffer's size
  // before the append (undone by DiscardStaged).
  std::vector<std::pair<tree_internal::SampleRef, uint32_t>> staged_appends_;  // write_mu_
  std::vector<FrameId> id_cache_;    // write_mu_: the fast path's ids of the last batch's ops
  int64_t fast_path_revisions_ = 0;  // write_mu_
  // Evicted snapshots and events that nobody else held, kept for reuse (write_mu_); a
  // snapshot here holds no event, and no nodes or names but the newest revision's; an event
  // no batch but a one-operation one.
  std::vector<std::shared_ptr<Snapshot>> spare_snapshots_;
  // (with their Snapshot::event_sample_serial_)
  std::vector<std::pair<std::shared_ptr<ChangeEvent>, uint64_t>> spare_events_;
  int64_t recycled_snapshots_ = 0;  // write_mu_
  int64_t recycled_events_ = 0;     // write_mu_
  mutable std::mutex mu_;           // guards retained_ and waiters_; held only to copy a pointer
  // The retained snapshots, oldest first; back() is the newest (never empty). Written under
  // both write_mu_ and mu_, so a writer (holding write_mu_) reads it without mu_.
  std::deque<std::shared_ptr<const Snapshot>> retained_;
  mutable std::condition_variable published_;  // signalled on every new revision with waiters
  mutable int waiters_ = 0;                    // mu_: threads in AwaitRevisionAfter
  std::atomic<int64_t> published_revision_{0};
};

// A per-thread handle for fast reads: it keeps the current snapshot and re-reads it only when
// the revision has changed, so concurrent readers share no written cache line. Not
// thread-safe itself: one per reader thread.
class SnapshotReader {
 public:
  explicit SnapshotReader(const FrameTree& tree) : tree_(&tree), cached_(tree.snapshot()) {}
  const Snapshot& Get() {
    if (tree_->revision() != cached_->revision()) cached_ = tree_->snapshot();
    return *cached_;
  }
  const std::shared_ptr<const Snapshot>& GetShared() {
    Get();
    return cached_;
  }

 private:
  const FrameTree* tree_;
  std::shared_ptr<const Snapshot> cached_;
};

// What the transform between a target and a source depends on at one snapshot: the edges on
// the path with the revisions that last modified them, the endpoints, and whether the path
// exists. Two equal signatures mean the same transform; computed once, it can be shared by
// every watcher of the pair at that revision.
class PairSignature {
 public:
  static PairSignature At(const Snapshot& snapshot, absl::string_view target,
                          absl::string_view source);
  bool operator==(const PairSignature& other) const = default;

 private:
  absl::StatusCode code_ = absl::StatusCode::kOk;
  // (edge id, modified revision) along the path, in walk order, then the endpoints.
  std::vector<std::pair<FrameId, int64_t>> edges_;
};

// Watches the path between a target and a source: Changed(snapshot) is true when any edge on
// the path, or the path itself (re-parenting, frames appearing or disappearing), differs from
// what the previous call saw. The first call is always true.
class PairWatch {
 public:
  PairWatch(std::string target, std::string source)
      : target_(std::move(target)), source_(std::move(source)) {}
  bool Changed(const Snapshot& snapshot);
  const std::string& target() const { return target_; }
  const std::string& source() const { return source_; }

 private:
  std::string target_;
  std::string source_;
  std::optional<PairSignature> last_;
};

}  // namespace frametree

#endif  // FRAMETREE_CORE_FRAME_TREE_H_
