#include "wire/frame_record.h"

#include <algorithm>
#include <variant>

#include "wire/time.h"
#include "wire/transform.h"

namespace frametree::wire {

v1::FrameKind ToProto(FrameKind kind) {
  return kind == FrameKind::kStatic ? v1::FRAME_KIND_STATIC : v1::FRAME_KIND_DYNAMIC;
}

FrameKind FrameKindFromProto(v1::FrameKind kind) {
  return kind == v1::FRAME_KIND_DYNAMIC ? FrameKind::kDynamic : FrameKind::kStatic;
}

void SortParentsFirst(std::vector<FrameRecord>& frames) {
  std::stable_sort(frames.begin(), frames.end(),
                   [](const FrameRecord& a, const FrameRecord& b) { return a.depth < b.depth; });
}

void ToProto(const FrameRecord& record, v1::Frame* out) {
  out->set_name(record.name);
  out->set_parent(record.parent);
  out->set_kind(ToProto(record.kind));
  if (!record.samples.empty()) ToProto(record.samples.back().X_PC, out->mutable_pose());
  if (record.kind == FrameKind::kDynamic) {
    if (!record.samples.empty()) {
      *out->mutable_oldest_stamp() = ToTimestamp(record.samples.front().stamp_ns);
      *out->mutable_newest_stamp() = ToTimestamp(record.samples.back().stamp_ns);
    }
    out->set_sample_count(static_cast<int64_t>(record.samples.size()));
    if (record.ttl_ns && *record.ttl_ns > 0) {
      *out->mutable_time_to_live() = ToDuration(*record.ttl_ns);
    }
    *out->mutable_history_window() = ToDuration(record.history.window_ns);
    out->set_max_samples(record.history.max_samples);
  }
  out->set_authority(record.authority);
  out->set_modified_revision(record.modified_revision);
  out->set_depth(record.depth);
  out->set_child_count(record.child_count);
}

v1::FrameChange::Kind ToProto(ChangeKind kind) {
  switch (kind) {
    case ChangeKind::kCreated:
      return v1::FrameChange::KIND_CREATED;
    case ChangeKind::kUpdated:
      return v1::FrameChange::KIND_UPDATED;
    case ChangeKind::kReparented:
      return v1::FrameChange::KIND_REPARENTED;
    case ChangeKind::kRetyped:
      return v1::FrameChange::KIND_RETYPED;
    case ChangeKind::kDeleted:
      return v1::FrameChange::KIND_DELETED;
    case ChangeKind::kExpired:
      return v1::FrameChange::KIND_EXPIRED;
  }
  return v1::FrameChange::KIND_UNSPECIFIED;
}

void ToProto(const ChangeEvent& event, const Snapshot* after, v1::WatchTreeEvent* out) {
  out->set_revision(event.revision);
  *out->mutable_commit_time() = ToTimestamp(event.commit_time_ns);
  out->set_authority(event.authority);
  for (const FrameChange& change : event.changes) {
    v1::FrameChange* c = out->add_changes();
    c->set_kind(ToProto(change.kind));
    absl::StatusOr<FrameRecord> record = after != nullptr && change.kind != ChangeKind::kDeleted &&
                                                 change.kind != ChangeKind::kExpired
                                             ? after->GetFrame(change.frame, true)
                                             : absl::NotFoundError("deleted");
    if (record.ok()) {
      ToProto(*record, c->mutable_frame());
    } else {
      c->mutable_frame()->set_name(change.frame);
      c->mutable_frame()->set_parent(change.parent);
    }
    // The samples this event wrote for the frame, with the stamps they were stored at.
    for (const FrameOp& op : event.batch.ops) {
      const auto* put = std::get_if<PutFrame>(&op);
      if (put == nullptr || put->name != change.frame || put->kind != FrameKind::kDynamic) continue;
      for (const PoseInput& pose : put->poses) {
        v1::Sample* sample = c->add_samples();
        if (pose.stamp_ns) *sample->mutable_stamp() = ToTimestamp(*pose.stamp_ns);
        ToProto(pose.X_PC.Canonicalized(), sample->mutable_pose());
      }
    }
  }
}

}  // namespace frametree::wire
