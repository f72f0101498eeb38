// TTL expiry: the frames whose last pose is older than their TTL, deleted as one revision.
#include <limits>
#include <memory>
#include <mutex>
#include <vector>

#include "frametree/core/frame_tree.h"
#include "internal/history.h"
#include "internal/tree_writer.h"

namespace frametree {

using tree_internal::ArrivalAt;
using tree_internal::ResolveHistory;
using tree_internal::SaturatingSub;

// Deletes the frames whose TTL elapsed at `now`; appends the DeleteFrames to `ops`.
void TreeWriter::Expire(TimeNs now, std::vector<FrameOp>* ops) {
  std::vector<FrameId> expired;
  if (ttl_frames_ == nullptr) return;
  // Only the frames with a TTL (the base's set), in id order as a scan of all would find them.
  ttl_frames_->ForEach([&](FrameId i) {
    const FrameNode& n = nodes_.Get(i);
    if (!n.has_ttl()) return;
    const TimeNs arrival = ArrivalAt(n, ResolveHistory(n, std::numeric_limits<int64_t>::max()));
    if (SaturatingSub(now, arrival) >= *n.info->ttl_ns) expired.push_back(i);
  });
  for (FrameId id : expired) {
    if (!nodes_.Get(id).alive) continue;  // already gone with an expired ancestor
    ops->push_back(DeleteFrame{nodes_.Get(id).info->name, true});
    DeleteSubtree(id);
  }
}

absl::StatusOr<std::shared_ptr<const ChangeEvent>> FrameTree::StageExpiryLocked(TimeNs now_ns) {
  std::shared_ptr<const Snapshot> base = StagedBaseLocked();
  const int64_t revision = base->revision() + 1;
  TreeWriter writer(*base, options_, &free_ids_, revision, now_ns, options_.expiry_authority, true,
                    &staged_appends_);
  auto event = std::make_shared<ChangeEvent>();
  writer.Expire(now_ns, &event->batch.ops);
  if (writer.empty()) return std::shared_ptr<const ChangeEvent>();
  event->revision = revision;
  event->commit_time_ns = now_ns;
  event->source = EventSource::kExpiry;
  event->authority = options_.expiry_authority;
  event->batch.authority = options_.expiry_authority;
  event->changes = writer.TakeChanges();
  if (staged_.empty()) free_ids_before_staging_ = free_ids_;
  staged_.push_back(writer.Finish(event));
  ReleaseSpareTablesLocked();
  return staged_.back()->event();
}

absl::StatusOr<std::shared_ptr<const ChangeEvent>> FrameTree::ExpireStale(TimeNs now_ns) {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  if (!staged_.empty()) {
    return absl::FailedPreconditionError(
        "ExpireStale: revisions are staged; publish or discard them first");
  }
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> event = StageExpiryLocked(now_ns);
  if (event.ok() && *event != nullptr) PublishStagedLocked();
  return event;
}

absl::StatusOr<std::shared_ptr<const ChangeEvent>> FrameTree::StageExpiry(TimeNs now_ns) {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  return StageExpiryLocked(now_ns);
}

}  // namespace frametree
