// Replay of persisted events, and trees restored from frame records.
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/status_macros.h"
#include "internal/tree_writer.h"

namespace frametree {

absl::Status FrameTree::Replay(const ChangeEvent& recorded, bool allow_gap) {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  if (!staged_.empty()) {
    return absl::FailedPreconditionError(
        "Replay: revisions are staged; publish or discard them first");
  }
  std::shared_ptr<const Snapshot> base = snapshot();
  if (recorded.revision <= base->revision() ||
      (!allow_gap && recorded.revision != base->revision() + 1)) {
    return absl::FailedPreconditionError(absl::StrCat("cannot replay revision ", recorded.revision,
                                                      ": the tree is at ", base->revision()));
  }
  auto event = std::make_shared<ChangeEvent>(recorded);
  event->batch.expected_revision.reset();
  const bool expiry = recorded.source == EventSource::kExpiry;
  TreeWriter writer(*base, options_, &free_ids_, recorded.revision, recorded.commit_time_ns,
                    recorded.authority, expiry);
  writer.ReserveChanges(event->batch.ops.size());
  for (std::size_t i = 0; i < event->batch.ops.size(); ++i) {
    FRAMETREE_RETURN_IF_ERROR(writer.Apply(event->batch.ops[i], i));
  }
  event->changes = writer.TakeChanges();
  Publish(writer.Finish(event));
  ReleaseSpareTablesLocked();
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<FrameTree>> FrameTree::Restore(
    FrameTreeOptions options, int64_t revision, TimeNs commit_time_ns,
    const std::vector<FrameRecord>& frames) {
  if (revision < 0) {
    return absl::InvalidArgumentError(absl::StrCat("revision must be >= 0, got ", revision));
  }
  auto tree = std::make_unique<FrameTree>(std::move(options));
  std::lock_guard<std::mutex> write_lock(tree->write_mu_);
  std::shared_ptr<const Snapshot> base = tree->snapshot();
  TreeWriter writer(*base, tree->options_, &tree->free_ids_, revision, commit_time_ns, "", false);
  // Parents first: repeatedly restore records whose parent exists.
  absl::flat_hash_set<std::string> names;
  for (const FrameRecord& r : frames) names.insert(r.name);
  std::vector<const FrameRecord*> pending;
  for (const FrameRecord& r : frames) pending.push_back(&r);
  absl::flat_hash_set<std::string> done;
  while (!pending.empty()) {
    std::vector<const FrameRecord*> next;
    for (const FrameRecord* r : pending) {
      if (!r->parent.empty() && !done.contains(r->parent)) {
        if (!names.contains(r->parent)) {
          return absl::NotFoundError(absl::StrCat("parent '", r->parent, "' of frame '", r->name,
                                                  "' is not among the records"));
        }
        next.push_back(r);
        continue;
      }
      FRAMETREE_RETURN_IF_ERROR(writer.Restore(*r));
      done.insert(r->name);
    }
    if (next.size() == pending.size()) {
      return absl::FailedPreconditionError(
          absl::StrCat("the records' parents form a cycle (e.g. frame '", next[0]->name, "')"));
    }
    pending = std::move(next);
  }
  writer.TakeChanges();
  std::shared_ptr<Snapshot> snap = writer.Finish(nullptr);
  {
    std::lock_guard<std::mutex> lock(tree->mu_);
    tree->retained_.clear();
    tree->retained_.push_back(snap);
    tree->published_revision_.store(revision, std::memory_order_release);
  }
  return tree;
}

absl::Status FrameTree::Reset(int64_t revision, TimeNs commit_time_ns,
                              const std::vector<FrameRecord>& frames) {
  FRAMETREE_ASSIGN_OR_RETURN(std::unique_ptr<FrameTree> fresh,
                             Restore(options_, revision, commit_time_ns, frames));
  std::lock_guard<std::mutex> write_lock(write_mu_);
  if (!staged_.empty()) {
    return absl::FailedPreconditionError(
        "Reset: revisions are staged; publish or discard them first");
  }
  free_ids_ = std::move(fresh->free_ids_);
  ReleaseSpareTablesLocked();
  {
    std::lock_guard<std::mutex> lock(mu_);
    retained_ = std::move(fresh->retained_);
    published_revision_.store(revision, std::memory_order_release);
  }
  published_.notify_all();
  return absl::OkStatus();
}

}  // namespace frametree
