// CommitSample: one prepared sample appended in place, or committed as its batch.
#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <variant>

#include "frametree/core/frame_tree.h"
#include "frametree/core/status_macros.h"
#include "internal/snapshot_data.h"
#include "internal/tree_writer.h"

namespace frametree {

WriteBatch PreparedSample::ToBatch(const PoseInput& pose) const {
  WriteBatch batch;
  PutFrame put;
  put.name = frame_;
  put.parent = parent_;
  put.kind = FrameKind::kDynamic;
  put.poses.push_back(pose);
  batch.ops.push_back(std::move(put));
  batch.authority = authority_;
  return batch;
}

namespace {
// Assigns only when different: a reused string that already holds the value is left alone
// (comparing is cheaper than copying, and keeps its capacity either way).
inline void AssignIfDifferent(std::string& to, const std::string& from) {
  if (to != from) to.assign(from);
}
}  // namespace

uint64_t PreparedSample::NextSerial() {
  static std::atomic<uint64_t> next{1};
  return next.fetch_add(1, std::memory_order_relaxed);
}

const FrameNode* FrameTree::SampleTargetLocked(const Snapshot& base,
                                               PreparedSample& prepared) const {
  // The cached check: the same settings objects on the frame and its parent (see
  // PreparedSample::info_).
  if (prepared.tree_ == this && prepared.id_ != kNoFrame &&
      prepared.id_ < tree_internal::Data(base).nodes.size()) {
    const FrameNode& n = tree_internal::Data(base).nodes[prepared.id_];
    if (n.alive && n.info == prepared.info_ && n.parent == prepared.parent_id_ &&
        (n.parent == kNoFrame ||
         tree_internal::Data(base).nodes[n.parent].info == prepared.parent_info_)) {
      return &n;
    }
  }
  // The full check, by name: an existing frame with that parent and that last authority.
  prepared.tree_ = this;
  prepared.id_ = kNoFrame;
  prepared.info_.reset();
  prepared.parent_info_.reset();
  const FrameId id = tree_internal::Data(base).names->Find(prepared.frame_);
  if (id == kNoFrame) return nullptr;
  const FrameNode& n = tree_internal::Data(base).nodes[id];
  if (n.parent == kNoFrame ? !prepared.parent_.empty() : base.Name(n.parent) != prepared.parent_) {
    return nullptr;
  }
  if (n.info->authority != prepared.authority_) return nullptr;
  prepared.id_ = id;
  prepared.parent_id_ = n.parent;
  prepared.info_ = n.info;
  if (n.parent != kNoFrame) prepared.parent_info_ = tree_internal::Data(base).nodes[n.parent].info;
  return &n;
}

absl::StatusOr<int64_t> FrameTree::CommitSample(PreparedSample& prepared, const PoseInput& pose,
                                                ErrorDetail* detail) {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  if (!staged_.empty()) {
    return absl::FailedPreconditionError(
        "CommitSample: revisions are staged; publish or discard them first");
  }
  const Snapshot& base = *retained_.back();  // (changes only under write_mu_)
  const TimeNs now = options_.clock();
  const int64_t revision = base.revision() + 1;
  if (AppendSampleLocked(base, prepared, pose, revision, now)) return revision;
  // Everything else, as the batch it stands for.
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> event =
      StageLocked(prepared.ToBatch(pose), /*undoable=*/false, now, detail);
  if (!event.ok()) return event.status();
  PublishStagedLocked();
  return revision;
}

absl::Status FrameTree::ReplaySample(PreparedSample& prepared, const PoseInput& pose,
                                     int64_t revision, TimeNs commit_time_ns, bool allow_gap) {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  FRAMETREE_RETURN_IF_ERROR(CheckReplayLocked(revision, allow_gap));
  const Snapshot& base = *retained_.back();
  if (AppendSampleLocked(base, prepared, pose, revision, commit_time_ns)) return absl::OkStatus();
  ChangeEvent recorded;
  recorded.revision = revision;
  recorded.commit_time_ns = commit_time_ns;
  recorded.authority = prepared.authority();
  recorded.batch = prepared.ToBatch(pose);
  return ReplayLocked(recorded);
}

bool FrameTree::AppendSampleLocked(const Snapshot& base, PreparedSample& prepared,
                                   const PoseInput& pose, int64_t revision, TimeNs now) {
  const TimeNs stamp = pose.stamp_ns.value_or(now);
  // The conditions of TreeWriter::FastAppend for this one operation: an existing dynamic frame
  // with the same parent and the frame's last authority, a stamp newer than its newest, room
  // in its buffer. (No TTL or history change: the batch sets neither.)
  SampleBuffer* buffer = nullptr;
  if (const FrameNode* n = SampleTargetLocked(base, prepared);
      n != nullptr && n->kind == FrameKind::kDynamic) {
    SampleBuffer* b = n->history.buffer.get();
    if (b != nullptr && b->CanTag(revision)) {
      const uint32_t size = b->size();  // the writer sees every slot
      if (size > 0 && size < b->capacity() && stamp > b->stamps()[size - 1]) buffer = b;
    }
  }
  if (buffer == nullptr) return false;
  // Nothing below can fail.
  buffer->Append(stamp, pose.X_PC, revision, now);
  uint64_t filled_by = 0;
  std::shared_ptr<ChangeEvent> event = NewEventLocked(&filled_by);  // every field is set below
  event->revision = revision;
  event->commit_time_ns = now;
  event->source = EventSource::kBatch;
  WriteBatch& batch = event->batch;
  if (filled_by != prepared.serial_) {
    // The batch as applied, in the reused event's storage when it has the same shape.
    AssignIfDifferent(event->authority, prepared.authority_);
    batch.expected_revision.reset();
    AssignIfDifferent(batch.authority, prepared.authority_);
    PutFrame* put = batch.ops.size() == 1 ? std::get_if<PutFrame>(&batch.ops[0]) : nullptr;
    if (put == nullptr) {
      batch.ops.clear();
      put = &std::get<PutFrame>(batch.ops.emplace_back(std::in_place_type<PutFrame>));
    }
    AssignIfDifferent(put->name, prepared.frame_);
    AssignIfDifferent(put->parent, prepared.parent_);
    put->kind = FrameKind::kDynamic;
    put->ttl_ns.reset();
    put->history.reset();
    if (put->poses.size() != 1) put->poses.resize(1);
    if (event->changes.size() != 1) event->changes.resize(1);
    FrameChange& change = event->changes[0];
    AssignIfDifferent(change.frame, prepared.frame_);
    change.kind = ChangeKind::kUpdated;
    AssignIfDifferent(change.parent, prepared.parent_);
  }
  // (Else this PreparedSample filled the event last: every field but these is as it left it.)
  PoseInput& recorded = std::get<PutFrame>(batch.ops[0]).poses[0];
  recorded.stamp_ns = stamp;
  recorded.X_PC = pose.X_PC;
  // A snapshot sharing every node and name with the base.
  std::shared_ptr<Snapshot> snap =
      TreeWriter::SharingSnapshot(base, revision, now, &spare_snapshots_);
  snap->event_ = std::move(event);
  snap->event_sample_serial_ = prepared.serial_;
  ++fast_path_revisions_;
  Publish(std::move(snap));
  return true;
}

}  // namespace frametree
