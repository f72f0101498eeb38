// TreeWriter's fast path: a batch that only appends samples, sharing every node.
#include <algorithm>
#include <memory>
#include <optional>
#include <vector>

#include "absl/container/inlined_vector.h"
#include "frametree/core/frame_tree.h"
#include "internal/tree_writer.h"

namespace frametree {

std::shared_ptr<Snapshot> TreeWriter::FastAppend(const Snapshot& base, WriteBatch& batch,
                                                 int64_t revision, TimeNs now, AppendLog* log,
                                                 std::vector<FrameChange>* changes,
                                                 std::vector<FrameId>* id_cache,
                                                 std::vector<std::shared_ptr<Snapshot>>* spares) {
  absl::InlinedVector<SampleBuffer*, 16> buffers;
  absl::InlinedVector<FrameId, 16> ids;
  for (const FrameOp& op : batch.ops) {
    const PutFrame* put = std::get_if<PutFrame>(&op);
    if (put == nullptr || put->kind != FrameKind::kDynamic || put->poses.empty()) {
      return nullptr;
    }
    const std::size_t k = ids.size();
    FrameId id = k < id_cache->size() ? (*id_cache)[k] : kNoFrame;
    if (id == kNoFrame || id >= tree_internal::Data(base).nodes.size() ||
        !tree_internal::Data(base).nodes[id].alive ||
        tree_internal::Data(base).nodes[id].info->name != put->name) {
      id = tree_internal::Data(base).names->Find(put->name);
      if (id == kNoFrame) return nullptr;
      if (k < id_cache->size()) {
        (*id_cache)[k] = id;
      } else if (k < 256) {
        id_cache->push_back(id);
      }
    }
    const FrameNode& n = tree_internal::Data(base).nodes[id];
    if (n.kind != FrameKind::kDynamic) return nullptr;
    if (n.parent == kNoFrame ? !put->parent.empty() : base.Name(n.parent) != put->parent) {
      return nullptr;
    }
    const FrameInfo& info = *n.info;
    if (info.authority != batch.authority) return nullptr;
    if (put->ttl_ns.has_value()) {
      if (*put->ttl_ns < 0) return nullptr;
      const std::optional<TimeNs> ttl = *put->ttl_ns > 0 ? put->ttl_ns : std::optional<TimeNs>();
      if (ttl != info.ttl_ns) return nullptr;
    }
    if (put->history.has_value() && (put->history->window_ns != info.history.window_ns ||
                                     put->history->max_samples != info.history.max_samples)) {
      return nullptr;
    }
    SampleBuffer* b = n.history.buffer.get();
    if (b == nullptr || !b->CanTag(revision)) return nullptr;
    const uint32_t size = b->size();  // the writer sees every slot
    if (static_cast<uint64_t>(size) + put->poses.size() > b->capacity()) return nullptr;
    TimeNs newest = b->stamps()[size - 1];
    for (const PoseInput& p : put->poses) {
      const TimeNs t = p.stamp_ns.value_or(now);
      if (t <= newest) return nullptr;
      newest = t;
    }
    ids.push_back(id);
    buffers.push_back(b);
  }
  if (ids.size() > 1) {
    absl::InlinedVector<FrameId, 16> sorted = ids;
    std::sort(sorted.begin(), sorted.end());
    if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end()) return nullptr;
  }
  // Nothing below can fail.
  const std::size_t n = batch.ops.size();
  const std::size_t reused = std::min(changes->size(), n);
  changes->resize(reused);
  if (changes->capacity() < n) changes->reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    PutFrame& put = std::get<PutFrame>(batch.ops[i]);
    SampleBuffer* b = buffers[i];
    if (log != nullptr)
      log->emplace_back(tree_internal::Data(base).nodes[ids[i]].history.buffer, b->size());
    for (PoseInput& p : put.poses) {
      if (!p.stamp_ns.has_value()) p.stamp_ns = now;  // recorded in the event
      b->Append(*p.stamp_ns, p.X_PC, revision, now);
    }
    if (i < reused) {
      // A publisher sends the same frames every tick, so a reused entry often names them
      // already (comparing is cheaper than copying).
      FrameChange& c = (*changes)[i];
      if (c.frame != put.name) c.frame.assign(put.name);
      c.kind = ChangeKind::kUpdated;
      if (c.parent != put.parent) c.parent.assign(put.parent);
    } else {
      changes->push_back(FrameChange{put.name, ChangeKind::kUpdated, put.parent});
    }
  }
  return SharingSnapshot(base, revision, now, spares);
}

// A snapshot at `revision` that shares `base`'s node table and names (its event still to be
// set): a spare one refilled, or a new one.
std::shared_ptr<Snapshot> TreeWriter::SharingSnapshot(
    const Snapshot& base, int64_t revision, TimeNs now,
    std::vector<std::shared_ptr<Snapshot>>* spares) {
  std::shared_ptr<Snapshot> snap;
  if (!spares->empty()) {
    snap = std::move(spares->back());
    spares->pop_back();
  } else {
    snap = std::make_shared<tree_internal::SnapshotData>();
  }
  snap->revision_ = revision;
  snap->commit_time_ns_ = now;
  snap->frame_count_ = base.frame_count_;
  tree_internal::Data(*snap).nodes = tree_internal::Data(base).nodes;
  tree_internal::Data(*snap).names = tree_internal::Data(base).names;
  tree_internal::Data(*snap).ttl_frames = tree_internal::Data(base).ttl_frames;
  tree_internal::Data(*snap).replaced_bytes = 0;  // (appends in place replace nothing)
  return snap;
}

}  // namespace frametree
