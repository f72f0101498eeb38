// TreeWriter: builds the next snapshot from a base, one operation at a time. Any error
// abandons the writer; the base is never modified (appends to a shared sample buffer go past
// every published view, see SampleBuffer).
#ifndef FRAMETREE_TREE_INTERNAL_TREE_WRITER_H_
#define FRAMETREE_TREE_INTERNAL_TREE_WRITER_H_

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <variant>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/container/inlined_vector.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "frametree/core/error_detail.h"
#include "frametree/core/frame_tree.h"
#include "internal/frame_node.h"
#include "internal/history.h"
#include "internal/name_index.h"
#include "internal/persistent_table.h"
#include "internal/sample_buffer.h"
#include "internal/snapshot_data.h"

namespace frametree {
using tree_internal::FrameInfo;
using tree_internal::FrameNode;
using tree_internal::HistoryView;
using tree_internal::NameIndex;
using tree_internal::PersistentTable;
using tree_internal::SampleBuffer;

// Where in a batch an error is: an operation, and one of its poses.
struct FieldName {
  std::size_t op;
  int pose = -1;
};

// An operation's refusal: the status reads "ops[3].poses[1]" (with `part`'s ".name",
// ".parent" or ".pose") + detail.reason, and `*out`, when given, gets `detail` with the
// field's op, pose and part filled in.
absl::Status RefuseOp(absl::StatusCode code, const FieldName& field, ErrorDetail::Field part,
                      ErrorDetail detail, ErrorDetail* out);

// A name check that formats the error only when the name is invalid; `frame` is the frame the
// error is about.
absl::Status CheckName(absl::string_view name, const FieldName& field, ErrorDetail::Field part,
                       absl::string_view frame, ErrorDetail* out);

// In-place appends to sample buffers shared with the base, with each buffer's size before the
// append, so that discarded staged revisions can be undone (FrameTree::DiscardStaged).
using AppendLog = std::vector<std::pair<tree_internal::SampleRef, uint32_t>>;

class TreeWriter {
 public:
  TreeWriter(const Snapshot& base, const FrameTreeOptions& options, std::vector<FrameId>* free_ids,
             int64_t revision, TimeNs commit_time, absl::string_view authority, bool expiry,
             AppendLog* append_log = nullptr)
      : options_(options),
        append_log_(append_log),
        free_ids_(free_ids),
        nodes_(tree_internal::Data(base).nodes),
        names_(tree_internal::Data(base).names),
        ttl_frames_(tree_internal::Data(base).ttl_frames),
        frame_count_(base.frame_count_),
        revision_(revision),
        commit_time_(commit_time),
        authority_(authority),
        expiry_(expiry) {}

  // `detail`, when given, gets the structured form of an error.
  absl::Status Apply(FrameOp& op, std::size_t index, ErrorDetail* detail = nullptr) {
    detail_ = detail;
    const FieldName field{index};
    if (auto* put = std::get_if<PutFrame>(&op)) return ApplyPut(*put, field);
    if (auto* move = std::get_if<MoveFrame>(&op)) return ApplyMove(*move, field);
    return ApplyDelete(std::get<DeleteFrame>(op), field);
  }

  // Deletes the frames whose TTL elapsed at `now`; appends the DeleteFrames to `ops`
  // (expiry.cc).
  void Expire(TimeNs now, std::vector<FrameOp>* ops);
  // Restore: creates a frame from a record (parents first) whose name is not in the tree and
  // whose parent is `parent` (kNoFrame: a root), as FrameTree::Restore has checked; returns
  // the frame's id.
  absl::StatusOr<FrameId> Restore(const FrameRecord& r, FrameId parent);

  // The fast path of a batch that only appends samples to existing dynamic frames (same
  // parent and kind, the same settings and authority, every stamp newer than the frame's
  // newest, room in its buffer, each frame once): no node changes, so the next snapshot shares
  // the base's nodes and names, and each new sample is appended in place tagged with
  // `revision` (older snapshots do not see it). Returns nullptr, having changed nothing, when
  // the batch does not qualify (the general writer then applies it, with the same result).
  // `id_cache`: the frame ids the previous batches' ops had, by position (a hint, checked).
  // `spares`: snapshots to reuse (one is taken when the batch qualifies). `changes` may hold
  // a reused event's entries: they are overwritten in place (their strings keep capacity).
  static std::shared_ptr<Snapshot> FastAppend(const Snapshot& base, WriteBatch& batch,
                                              int64_t revision, TimeNs now, AppendLog* log,
                                              std::vector<FrameChange>* changes,
                                              std::vector<FrameId>* id_cache,
                                              std::vector<std::shared_ptr<Snapshot>>* spares);
  // A snapshot at `revision` that shares `base`'s node table and names (its event still to be
  // set): a spare one refilled, or a new one.
  static std::shared_ptr<Snapshot> SharingSnapshot(const Snapshot& base, int64_t revision,
                                                   TimeNs now,
                                                   std::vector<std::shared_ptr<Snapshot>>* spares);

  std::vector<FrameChange> TakeChanges();
  bool empty() const { return changes_.empty(); }
  void ReserveChanges(std::size_t n) {
    changes_.reserve(n);
    change_ids_.reserve(n);
  }

  // A writer abandoned on an error undoes its in-place appends: their slots carry the
  // revision number the next commit will use.
  ~TreeWriter();
  TreeWriter(const TreeWriter&) = delete;
  TreeWriter& operator=(const TreeWriter&) = delete;

  // The snapshot of the write, with `event`.
  std::shared_ptr<Snapshot> Finish(std::shared_ptr<const ChangeEvent> event);

 private:
  FrameId Find(absl::string_view name) const {
    return owned_names_ ? owned_names_->Find(name) : names_->Find(name);
  }
  // Brings a node's view up to the writer's base revision: the slots appended after it (by
  // commits that changed no node) join it, with the trim they caused and the revision and
  // commit time of the last of them. Every slot of a buffer is visible to the writer (the
  // slots of discarded staged revisions are truncated when they are discarded).
  static void Normalize(FrameNode& n) {
    if (!n.alive || n.kind != FrameKind::kDynamic || !n.history.buffer) return;
    HistoryView& h = n.history;
    const uint32_t size = h.buffer->size();
    if (size == h.end) return;
    n.modified_revision = h.buffer->revision(size - 1);
    n.last_arrival_ns = h.buffer->arrivals()[size - 1];
    h.begin = TrimmedBegin(h.buffer.get(), h.begin, size, n.info->history);
    h.end = size;
  }
  // The frames with a TTL after this write: the base's set, changed only where a node this
  // writer copied gained or lost one. O(copied nodes), plus O(set) when it changes.
  // `replaced_bytes` grows by what of the base's set the result no longer shares.
  std::shared_ptr<const tree_internal::TtlSet> TtlFramesAfter(std::size_t* replaced_bytes) const;
  // A writable node (normalized when its chunk is first copied, before any change).
  FrameNode& MutableNode(FrameId id) { return nodes_.Mutable(id, Normalize); }
  NameIndex& MutableNames() {
    if (!owned_names_) owned_names_ = std::make_shared<NameIndex>(*names_);
    return *owned_names_;
  }
  const std::string& NameOf(FrameId id) const { return nodes_.Get(id).info->name; }
  // `id`: the frame's id after the change (kNoFrame for a deletion).
  // `last_parent`: for a deletion, the frame's parent before it (kept in the change).
  void Record(const std::string& frame, FrameId id, ChangeKind kind,
              std::string last_parent = std::string());
  std::shared_ptr<const FrameInfo> InfoWithAuthority(const std::shared_ptr<const FrameInfo>& info);
  // What is wrong with `h` ("history.window_ns must be > 0, got 0"), or "" when nothing is.
  static std::string LimitsProblem(const HistoryLimits& h);
  // An error of the operation `field`, in `detail_` too.
  absl::Status Refuse(absl::StatusCode code, const FieldName& field, ErrorDetail::Field part,
                      absl::string_view frame, std::string reason) const;
  FrameId Create(const std::string& name, FrameId parent, FrameKind kind,
                 std::shared_ptr<const FrameInfo> info);
  // Every descendant of `root` (not `root` itself). O(frames).
  std::vector<FrameId> Descendants(FrameId root) const;
  void Remove(FrameId id);
  void DeleteSubtree(FrameId id);
  // Inserts one sample into a dynamic edge (see docs/semantics.md, "History").
  absl::Status InsertSample(FrameNode& n, TimeNs stamp, const RigidTransform& X_PC,
                            const FieldName& field);
  // Copies the view into a new buffer, inserting (or, with `replace`, overwriting) the sample
  // at position `pos`.
  void Rebuild(HistoryView& h, const HistoryLimits& limits, uint32_t pos, const TimeNs* stamp,
               const RigidTransform* X_PC, bool replace);
  static void Trim(HistoryView& h, const HistoryLimits& limits);
  absl::Status ApplyPut(PutFrame& op, const FieldName& field);
  absl::Status ApplyMove(MoveFrame& op, const FieldName& field);
  absl::Status ApplyDelete(const DeleteFrame& op, const FieldName& field);

  const FrameTreeOptions& options_;
  AppendLog* append_log_;
  AppendLog own_appends_;  // in-place appends to buffers shared with the base
  std::vector<FrameId>* free_ids_;
  std::size_t taken_ids_ = 0;
  std::vector<FrameId> freed_ids_;
  PersistentTable<FrameNode>::Builder nodes_;
  std::shared_ptr<const NameIndex> names_;
  std::shared_ptr<NameIndex> owned_names_;
  std::shared_ptr<const tree_internal::TtlSet> ttl_frames_;  // the base's (SnapshotData)
  int32_t frame_count_;
  int64_t revision_;
  TimeNs commit_time_;
  absl::string_view authority_;
  bool expiry_;
  ErrorDetail* detail_ = nullptr;  // Apply's
  std::vector<FrameChange> changes_;
  absl::InlinedVector<FrameId, 4> change_ids_;  // beside changes_
  absl::flat_hash_map<std::string, std::size_t> change_index_;
};
}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_TREE_WRITER_H_
