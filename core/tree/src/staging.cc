// Two-phase commit: revisions staged on top of each other, then published or discarded.
#include <memory>
#include <mutex>
#include <optional>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/status_macros.h"
#include "internal/tree_writer.h"

namespace frametree {

absl::StatusOr<std::shared_ptr<const ChangeEvent>> FrameTree::StageLocked(
    WriteBatch&& batch, bool undoable, std::optional<TimeNs> clock_read, ErrorDetail* detail) {
  // Kept alive by retained_ or staged_ (both change only under write_mu_).
  const Snapshot* base = staged_.empty() ? retained_.back().get() : staged_.back().get();
  if (batch.ops.empty()) return absl::InvalidArgumentError("ops: the batch has no operations");
  if (batch.expected_revision.has_value() && *batch.expected_revision != base->revision()) {
    return absl::AbortedError(absl::StrCat("expected_revision ", *batch.expected_revision,
                                           " does not match: the tree is at revision ",
                                           base->revision()));
  }
  const TimeNs now = clock_read.has_value() ? *clock_read : options_.clock();
  const int64_t revision = base->revision() + 1;
  std::shared_ptr<ChangeEvent> event = NewEventLocked();  // every field is set below
  AppendLog* log = undoable ? &staged_appends_ : nullptr;
  if (std::shared_ptr<Snapshot> fast = TreeWriter::FastAppend(
          *base, batch, revision, now, log, &event->changes, &id_cache_, &spare_snapshots_)) {
    event->revision = revision;
    event->commit_time_ns = now;
    event->source = EventSource::kBatch;
    if (event->authority != batch.authority) event->authority = batch.authority;  // (reused)
    event->batch = std::move(batch);
    fast->event_ = event;
    fast->event_sample_serial_ = 0;
    ++fast_path_revisions_;
    if (undoable && staged_.empty()) free_ids_before_staging_ = free_ids_;
    staged_.push_back(std::move(fast));
    return std::shared_ptr<const ChangeEvent>(std::move(event));
  }
  {
    TreeWriter writer(*base, options_, &free_ids_, revision, now, batch.authority, false, log);
    writer.ReserveChanges(batch.ops.size());  // (retained with the event: no growth slack)
    for (std::size_t i = 0; i < batch.ops.size(); ++i) {
      FRAMETREE_RETURN_IF_ERROR(writer.Apply(batch.ops[i], i, detail));
    }
    event->revision = revision;
    event->commit_time_ns = now;
    event->source = EventSource::kBatch;
    event->authority = batch.authority;
    event->changes = writer.TakeChanges();
    event->batch = std::move(batch);
    if (staged_.empty()) free_ids_before_staging_ = free_ids_;
    staged_.push_back(writer.Finish(event));
    ReleaseSpareTablesLocked();  // the newest tables change
    return staged_.back()->event();
  }
}

absl::StatusOr<std::shared_ptr<const ChangeEvent>> FrameTree::Stage(WriteBatch batch,
                                                                    ErrorDetail* detail) {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  return StageLocked(std::move(batch), /*undoable=*/true, std::nullopt, detail);
}

std::shared_ptr<const Snapshot> FrameTree::StagedBaseLocked() const {
  if (!staged_.empty()) return staged_.back();
  // retained_ changes only under write_mu_, which the caller holds, so it can be read without
  // mu_ (readers only copy from it).
  return retained_.back();
}

std::shared_ptr<const Snapshot> FrameTree::staged_snapshot() const {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  return StagedBaseLocked();
}

void FrameTree::PublishStagedLocked() {
  free_ids_before_staging_.clear();
  staged_appends_.clear();
  for (std::shared_ptr<Snapshot>& next : staged_) Publish(std::move(next));
  staged_.clear();  // keeps its capacity: the next commit does not allocate it again
}

void FrameTree::PublishStaged() {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  PublishStagedLocked();
}

void FrameTree::DiscardStaged() {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  if (staged_.empty()) return;
  // Forget the samples the staged revisions appended to shared buffers, newest first: their
  // revision numbers will be used again by the next commits.
  for (auto it = staged_appends_.rbegin(); it != staged_appends_.rend(); ++it) {
    it->first->Truncate(it->second);
  }
  staged_appends_.clear();
  staged_.clear();
  free_ids_ = std::move(free_ids_before_staging_);
  free_ids_before_staging_.clear();
}

}  // namespace frametree
