// Replay of persisted events, and trees restored from frame records.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/status_macros.h"
#include "internal/tree_writer.h"

namespace frametree {

namespace {

constexpr std::size_t kRoot = static_cast<std::size_t>(-1);

// The records' indices, every parent before its children, in O(records): a record's
// unplaced ancestors are placed (root first) before it; `parent` gets each record's parent's
// index (kRoot for a root). INVALID_ARGUMENT for a name given twice, NOT_FOUND for a parent
// that is not among the records, FAILED_PRECONDITION for parents that form a cycle (naming
// the first such record in the input).
absl::StatusOr<std::vector<std::size_t>> ParentsFirst(const std::vector<FrameRecord>& frames,
                                                      std::vector<std::size_t>& parent) {
  absl::flat_hash_map<absl::string_view, std::size_t> index;
  index.reserve(frames.size());
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (!index.try_emplace(frames[i].name, i).second) {
      return absl::InvalidArgumentError(absl::StrCat("frame '", frames[i].name, "' appears twice"));
    }
  }
  parent.assign(frames.size(), kRoot);
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const FrameRecord& r = frames[i];
    if (r.parent.empty()) continue;
    auto it = index.find(r.parent);
    if (it == index.end()) {
      return absl::NotFoundError(
          absl::StrCat("parent '", r.parent, "' of frame '", r.name, "' is not among the records"));
    }
    parent[i] = it->second;
  }
  enum : uint8_t { kUnplaced, kOnChain, kPlaced, kInCycle };
  std::vector<uint8_t> state(frames.size(), kUnplaced);
  std::vector<std::size_t> order;
  order.reserve(frames.size());
  std::vector<std::size_t> chain;
  bool cycle = false;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    // Up from i to a placed record, a root or a cycle (a record already on this chain, or
    // under a cycle found before).
    chain.clear();
    std::size_t a = i;
    while (a != kRoot && state[a] == kUnplaced) {
      state[a] = kOnChain;
      chain.push_back(a);
      a = parent[a];
    }
    if (a != kRoot && (state[a] == kOnChain || state[a] == kInCycle)) {
      for (std::size_t c : chain) state[c] = kInCycle;
      cycle = true;
      continue;
    }
    for (auto c = chain.rbegin(); c != chain.rend(); ++c) {
      state[*c] = kPlaced;
      order.push_back(*c);
    }
  }
  if (cycle) {
    std::size_t first = 0;
    while (state[first] != kInCycle) ++first;
    return absl::FailedPreconditionError(
        absl::StrCat("the records' parents form a cycle (e.g. frame '", frames[first].name, "')"));
  }
  return order;
}

}  // namespace

absl::Status FrameTree::Replay(const ChangeEvent& recorded, bool allow_gap) {
  std::lock_guard<std::mutex> write_lock(write_mu_);
  FRAMETREE_RETURN_IF_ERROR(CheckReplayLocked(recorded.revision, allow_gap));
  return ReplayLocked(recorded);
}

absl::Status FrameTree::CheckReplayLocked(int64_t revision, bool allow_gap) const {
  if (!staged_.empty()) {
    return absl::FailedPreconditionError(
        "Replay: revisions are staged; publish or discard them first");
  }
  const int64_t at = retained_.back()->revision();
  if (revision <= at || (!allow_gap && revision != at + 1)) {
    return absl::FailedPreconditionError(
        absl::StrCat("cannot replay revision ", revision, ": the tree is at ", at));
  }
  return absl::OkStatus();
}

absl::Status FrameTree::ReplayLocked(const ChangeEvent& recorded) {
  const Snapshot& base = *retained_.back();
  auto event = std::make_shared<ChangeEvent>(recorded);
  event->batch.expected_revision.reset();
  const bool expiry = recorded.source == EventSource::kExpiry;
  TreeWriter writer(base, options_, &free_ids_, recorded.revision, recorded.commit_time_ns,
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
  std::vector<std::size_t> parent;
  FRAMETREE_ASSIGN_OR_RETURN(std::vector<std::size_t> order, ParentsFirst(frames, parent));
  // Each record's frame id once restored (its parent's is known before it, by the order).
  std::vector<FrameId> ids(frames.size(), kNoFrame);
  for (std::size_t i : order) {
    FRAMETREE_ASSIGN_OR_RETURN(
        ids[i], writer.Restore(frames[i], parent[i] == kRoot ? kNoFrame : ids[parent[i]]));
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
