// FrameTree: construction, the published snapshots, the change feed, Commit.
#include "frametree/core/frame_tree.h"

#include <algorithm>
#include <chrono>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "internal/snapshot_data.h"

namespace frametree {

using tree_internal::NameIndex;

namespace {
// What the retention window holds, for the messages of compacted revisions.
std::string RetentionBounds(const FrameTreeOptions& options) {
  std::string out = absl::StrCat("the last ", options.retained_revisions);
  if (options.retained_bytes > 0) {
    absl::StrAppend(&out, ", fewer when the older ones pin more than ", options.retained_bytes,
                    " bytes");
  }
  return out;
}
}  // namespace

FrameTree::FrameTree(FrameTreeOptions options) : options_(std::move(options)) {
  if (!options_.clock) {
    // The system clock (CLOCK_REALTIME, a vDSO call): cheaper per commit than
    // absl::GetCurrentTimeNanos, which interpolates a cycle counter.
    options_.clock = [] {
      return static_cast<TimeNs>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                     std::chrono::system_clock::now().time_since_epoch())
                                     .count());
    };
  }
  if (options_.retained_revisions < 1) options_.retained_revisions = 1;
  if (options_.retained_bytes < 0) options_.retained_bytes = 0;
  auto empty = std::make_shared<tree_internal::SnapshotData>();
  empty->names = std::make_shared<const NameIndex>();
  std::lock_guard<std::mutex> lock(mu_);
  retained_.push_back(std::move(empty));
}

std::shared_ptr<const Snapshot> FrameTree::snapshot() const {
  std::lock_guard<std::mutex> lock(mu_);
  return retained_.back();
}

int64_t FrameTree::oldest_retained_revision() const {
  std::lock_guard<std::mutex> lock(mu_);
  return retained_.front()->revision();
}

int64_t FrameTree::retained_count() const {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int64_t>(retained_.size());
}

absl::StatusOr<std::shared_ptr<const Snapshot>> FrameTree::SnapshotAt(int64_t revision) const {
  std::lock_guard<std::mutex> lock(mu_);
  const int64_t current = retained_.back()->revision();
  const int64_t oldest = retained_.front()->revision();
  if (revision > current) {
    return absl::OutOfRangeError(absl::StrCat(
        "revision ", revision, " is not committed yet (the tree is at revision ", current, ")"));
  }
  if (revision < oldest) {
    return absl::OutOfRangeError(
        absl::StrCat("revision ", revision, " was compacted: only revisions ", oldest, " to ",
                     current, " are retained (", RetentionBounds(options_), ")"));
  }
  return retained_[RetainedIndexLocked(revision)];
}

FrameTree::~FrameTree() = default;

absl::StatusOr<std::vector<std::shared_ptr<const ChangeEvent>>> FrameTree::ChangesSince(
    int64_t after_revision) const {
  if (after_revision < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("after_revision must be >= 0, got ", after_revision));
  }
  std::lock_guard<std::mutex> lock(mu_);
  const int64_t current = retained_.back()->revision();
  const int64_t oldest = retained_.front()->revision();
  if (after_revision > current) {
    return absl::OutOfRangeError(absl::StrCat("revision ", after_revision,
                                              " is not committed yet (the tree is at revision ",
                                              current, ")"));
  }
  // The event of revision r lives in snapshot r; a restored tree's first snapshot has none.
  const bool oldest_has_event = retained_.front()->event() != nullptr;
  const int64_t first_event = oldest_has_event ? oldest : oldest + 1;
  if (after_revision + 1 < first_event) {
    return absl::OutOfRangeError(absl::StrCat("changes after revision ", after_revision,
                                              " were compacted: the change feed holds "
                                              "revisions ",
                                              first_event, " to ", current, " (",
                                              RetentionBounds(options_), ")"));
  }
  std::vector<std::shared_ptr<const ChangeEvent>> out;
  if (after_revision == current) return out;
  for (std::size_t i = after_revision < oldest ? 0 : RetainedIndexLocked(after_revision) + 1;
       i < retained_.size(); ++i) {
    if (retained_[i]->event() != nullptr) out.push_back(retained_[i]->event());
  }
  return out;
}

int64_t FrameTree::AwaitRevisionAfter(int64_t after_revision, absl::Time deadline) const {
  std::unique_lock<std::mutex> lock(mu_);
  ++waiters_;
  published_.wait_until(lock, absl::ToChronoTime(deadline),
                        [&] { return retained_.back()->revision() > after_revision; });
  --waiters_;
  return retained_.back()->revision();
}

absl::StatusOr<std::shared_ptr<const ChangeEvent>> FrameTree::Commit(WriteBatch batch,
                                                                     ErrorDetail* detail) {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  if (!staged_.empty()) {
    return absl::FailedPreconditionError(
        "Commit: revisions are staged; publish or discard them first");
  }
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> event =
      StageLocked(std::move(batch), /*undoable=*/false, std::nullopt, detail);
  if (event.ok()) PublishStagedLocked();
  return event;
}

}  // namespace frametree
