// Snapshot reads: frames, records, listings, sizes.
#include <algorithm>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "frametree/core/frame_tree.h"
#include "internal/history.h"
#include "internal/snapshot_data.h"

namespace frametree {

using tree_internal::ArrivalAt;
using tree_internal::EdgeView;
using tree_internal::FrameInfo;
using tree_internal::FrameNode;
using tree_internal::ModifiedAt;
using tree_internal::ResolveHistory;

FrameId Snapshot::Find(absl::string_view name) const { return data().names->Find(name); }

const std::string& Snapshot::Name(FrameId id) const { return data().nodes[id].info->name; }

absl::Status Snapshot::NotFound(absl::string_view name, absl::string_view role) const {
  return absl::NotFoundError(
      absl::StrCat(role, " frame '", name, "' does not exist (revision ", revision_, ")"));
}

int64_t Snapshot::ModifiedRevision(FrameId id) const {
  if (id < 0 || id >= data().nodes.size()) return 0;
  const FrameNode& n = data().nodes[id];
  if (!n.alive) return 0;
  return n.kind == FrameKind::kDynamic ? ModifiedAt(n, ResolveHistory(n, revision_))
                                       : n.modified_revision;
}

namespace {

FrameRecord MakeRecord(const Snapshot& snap, const FrameNode& n, bool with_samples) {
  FrameRecord r;
  r.name = n.info->name;
  r.parent = n.parent == kNoFrame ? "" : snap.Name(n.parent);
  r.kind = n.kind;
  r.modified_revision = n.modified_revision;
  r.last_arrival_ns = n.last_arrival_ns;
  if (n.kind == FrameKind::kStatic) {
    r.samples.push_back(Sample{0, n.static_X_PC()});
  } else {
    const EdgeView h = ResolveHistory(n, snap.revision());
    r.modified_revision = ModifiedAt(n, h);
    r.last_arrival_ns = ArrivalAt(n, h);
    if (with_samples) {
      r.samples.reserve(h.size());
      for (uint32_t i = 0; i < h.size(); ++i) r.samples.push_back(Sample{h.stamp(i), h.pose(i)});
    }
  }
  r.ttl_ns = n.info->ttl_ns;
  r.history = n.info->history;
  r.authority = n.info->authority;
  r.depth = n.depth;
  r.child_count = n.child_count;
  return r;
}

}  // namespace

absl::StatusOr<FrameRecord> Snapshot::GetFrame(absl::string_view name, bool with_samples) const {
  const FrameId id = Find(name);
  if (id == kNoFrame) return NotFound(name, "the");
  return MakeRecord(*this, data().nodes[id], with_samples);
}

std::optional<Sample> Snapshot::NewestSample(absl::string_view name) const {
  const FrameId id = Find(name);
  if (id == kNoFrame) return std::nullopt;
  const FrameNode& n = data().nodes[id];
  if (n.kind == FrameKind::kStatic) return Sample{0, n.static_X_PC()};
  const EdgeView h = ResolveHistory(n, revision_);
  if (h.empty()) return std::nullopt;
  const uint32_t last = h.size() - 1;
  return Sample{h.stamp(last), h.pose(last)};
}

std::optional<Snapshot::HistoryExtent> Snapshot::Extent(absl::string_view name) const {
  const FrameId id = Find(name);
  if (id == kNoFrame) return std::nullopt;
  const FrameNode& n = data().nodes[id];
  if (n.kind == FrameKind::kStatic) return std::nullopt;
  const EdgeView h = ResolveHistory(n, revision_);
  if (h.empty()) return HistoryExtent{};
  return HistoryExtent{h.size(), h.stamp(0), h.stamp(h.size() - 1)};
}

absl::StatusOr<std::vector<FrameRecord>> Snapshot::ListFrames(absl::string_view subtree_root,
                                                              bool with_samples) const {
  FrameId root = kNoFrame;
  if (!subtree_root.empty()) {
    root = Find(subtree_root);
    if (root == kNoFrame) return NotFound(subtree_root, "subtree root");
  }
  std::vector<FrameRecord> out;
  for (FrameId i = 0; i < data().nodes.size(); ++i) {
    const FrameNode& n = data().nodes[i];
    if (!n.alive) continue;
    if (root != kNoFrame) {
      FrameId a = i;
      while (a != kNoFrame && a != root) a = data().nodes[a].parent;
      if (a != root) continue;
    }
    out.push_back(MakeRecord(*this, n, with_samples));
  }
  std::sort(out.begin(), out.end(),
            [](const FrameRecord& x, const FrameRecord& y) { return x.name < y.name; });
  return out;
}

std::size_t tree_internal::NameIndex::AllocatedBytes() const {
  std::size_t bytes = sizeof(*this);
  for (const auto& g : groups_) {
    bytes += sizeof(Group);
    for (std::size_t s = 0; s < kShardsPerGroup; ++s) {
      if (g->shards[s]->capacity() == 0) continue;  // (the empty shards are one, shared)
      bytes += sizeof(Shard) + g->shards[s]->capacity() * (sizeof(Shard::value_type) + 1) +
               g->string_bytes[s];
    }
  }
  return bytes;
}

std::size_t Snapshot::ApproximateBytes() const {
  std::size_t bytes =
      sizeof(*this) + data().nodes.AllocatedBytes() + data().names->AllocatedBytes();
  for (FrameId i = 0; i < data().nodes.size(); ++i) {
    const FrameNode& n = data().nodes[i];
    if (!n.alive) continue;
    if (n.history.buffer) bytes += n.history.buffer->AllocatedBytes();
    if (n.static_pose) bytes += n.static_pose->AllocatedBytes();
    bytes += sizeof(FrameInfo) + 16;  // the info block and its control block
    if (n.info->name.capacity() > 15) bytes += n.info->name.capacity() + 1;
  }
  return bytes;
}

}  // namespace frametree
