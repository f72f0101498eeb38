// Implementation details of the frame tree's immutable snapshots. Not part of the API: use
// frame_tree.h. Kept in a header so the snapshot's hot lookup path can be inlined.
#ifndef FRAMETREE_CORE_FRAME_TREE_INTERNAL_H_
#define FRAMETREE_CORE_FRAME_TREE_INTERNAL_H_

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/container/inlined_vector.h"
#include "absl/strings/string_view.h"
#include "frametree/core/frame_tree_types.h"
#include "frametree/core/rigid_transform.h"

namespace frametree {

using FrameId = int32_t;
inline constexpr FrameId kNoFrame = -1;

namespace tree_internal {

// Contiguous sample storage of one dynamic edge, shared by the snapshots that see it. Stamps
// and poses are separate arrays (binary search touches only stamps). The capacity is fixed at
// construction. Only the (single) writer appends, and only past every published view's end:
// a snapshot sees the slots [begin, end) of its HistoryView, which never change once
// published, so readers need no lock.
class SampleBuffer {
 public:
  explicit SampleBuffer(uint32_t capacity) : capacity_(capacity) {
    stamps_.reserve(capacity);
    poses_.reserve(capacity);
    stamp_data_ = stamps_.data();
    pose_data_ = poses_.data();
  }
  SampleBuffer(const SampleBuffer&) = delete;
  SampleBuffer& operator=(const SampleBuffer&) = delete;

  uint32_t capacity() const { return capacity_; }
  // Writer only.
  uint32_t size() const { return static_cast<uint32_t>(stamps_.size()); }
  void Append(TimeNs stamp, const RigidTransform& X_PC) {  // precondition: size() < capacity()
    stamps_.push_back(stamp);
    poses_.push_back(X_PC);
  }
  const TimeNs* stamps() const { return stamp_data_; }
  const RigidTransform* poses() const { return pose_data_; }
  std::size_t AllocatedBytes() const {
    return sizeof(*this) + capacity_ * (sizeof(TimeNs) + sizeof(RigidTransform));
  }

 private:
  uint32_t capacity_;
  std::vector<TimeNs> stamps_;
  std::vector<RigidTransform> poses_;
  const TimeNs* stamp_data_;
  const RigidTransform* pose_data_;
};

// The samples [begin, end) of a buffer, oldest first.
struct HistoryView {
  std::shared_ptr<SampleBuffer> buffer;
  uint32_t begin = 0;
  uint32_t end = 0;

  uint32_t size() const { return end - begin; }
  bool empty() const { return end == begin; }
  TimeNs stamp(uint32_t i) const { return buffer->stamps()[begin + i]; }
  const RigidTransform& pose(uint32_t i) const { return buffer->poses()[begin + i]; }
  TimeNs oldest() const { return stamp(0); }
  TimeNs newest() const { return stamp(size() - 1); }
};

// The rarely-read part of a frame, shared between revisions until it changes.
struct FrameInfo {
  std::string name;
  std::string authority;
  std::optional<TimeNs> ttl_ns;
  HistoryLimits history;
};

// One frame as a snapshot sees it. The hot fields of the lookup walk come first.
struct FrameNode {
  FrameId parent = kNoFrame;
  int32_t depth = 0;
  bool alive = false;
  FrameKind kind = FrameKind::kStatic;
  int32_t child_count = 0;
  // Dynamic frames: the newest sample of `history` (nullptr when it is empty) and its stamp,
  // so a latest lookup reads one node per edge. Derived: set by TreeWriter::Finish for every
  // node the write touched (see PersistentTable::Builder::ForEachOwned).
  const RigidTransform* newest_pose = nullptr;
  TimeNs newest_stamp = 0;
  RigidTransform X_PC = RigidTransform::Identity();  // static frames
  HistoryView history;                               // dynamic frames
  int64_t modified_revision = 0;
  TimeNs last_arrival_ns = 0;
  std::shared_ptr<const FrameInfo> info;
};

// A persistent (copy-on-write) array of T indexed by FrameId: groups of chunks of items. A
// writer copies only the group and chunk it changes, so a commit costs O(chunk + group +
// frames / items per group) pointer copies, and a read is three dependent loads.
template <typename T>
class PersistentTable {
 public:
  static constexpr int kChunkBits = 4;  // 16 items per chunk
  static constexpr int kGroupBits = 5;  // 32 chunks per group
  static constexpr int32_t kChunkSize = 1 << kChunkBits;
  static constexpr int32_t kGroupSize = 1 << kGroupBits;
  static constexpr int32_t kItemsPerGroup = kChunkSize * kGroupSize;

  struct Chunk {
    std::array<T, kChunkSize> items;
  };
  struct Group {
    std::array<std::shared_ptr<const Chunk>, kGroupSize> chunks;
  };

  int32_t size() const { return size_; }
  const T& operator[](FrameId i) const {
    // The first group is cached: for trees of up to 512 frames a read is two dependent loads.
    const Group* group =
        i < kItemsPerGroup ? first_group_ : groups_[i >> (kChunkBits + kGroupBits)].get();
    return group->chunks[(i >> kChunkBits) & (kGroupSize - 1)]->items[i & (kChunkSize - 1)];
  }

  // Accumulates the changes of one write on top of a base table.
  class Builder {
   public:
    explicit Builder(const PersistentTable& base)
        : groups_(base.groups_), owned_groups_(base.groups_.size(), nullptr), size_(base.size_) {}

    int32_t size() const { return size_; }
    const T& Get(FrameId i) const {
      return groups_[i >> (kChunkBits + kGroupBits)]
          ->chunks[(i >> kChunkBits) & (kGroupSize - 1)]
          ->items[i & (kChunkSize - 1)];
    }
    // A writable item, copying its chunk and group on first use.
    T& Mutable(FrameId i) {
      const std::size_t g = static_cast<std::size_t>(i >> (kChunkBits + kGroupBits));
      Group* group = owned_groups_[g];
      if (group == nullptr) {
        auto copy = std::make_shared<Group>(*groups_[g]);
        group = copy.get();
        groups_[g] = std::move(copy);
        owned_groups_[g] = group;
      }
      const int32_t chunk_key = i >> kChunkBits;
      Chunk* chunk = nullptr;
      for (const auto& [key, owned] : owned_chunks_) {
        if (key == chunk_key) {
          chunk = owned;
          break;
        }
      }
      if (chunk == nullptr) {
        std::shared_ptr<const Chunk>& slot = group->chunks[chunk_key & (kGroupSize - 1)];
        auto copy = slot ? std::make_shared<Chunk>(*slot) : std::make_shared<Chunk>();
        chunk = copy.get();
        slot = std::move(copy);
        owned_chunks_.emplace_back(chunk_key, chunk);
      }
      return chunk->items[i & (kChunkSize - 1)];
    }
    // Appends a default item and returns its index.
    FrameId Grow() {
      const FrameId i = size_++;
      if (static_cast<std::size_t>(i) >= groups_.size() * kItemsPerGroup) {
        groups_.push_back(std::make_shared<const Group>());
        owned_groups_.push_back(nullptr);
      }
      return i;
    }
    // Calls fn(T&) on every item of the chunks this builder copied (a superset of the items
    // it changed).
    template <typename Fn>
    void ForEachOwned(Fn fn) {
      for (auto& [key, chunk] : owned_chunks_) {
        for (T& item : chunk->items) fn(item);
      }
    }
    PersistentTable Build() && {
      PersistentTable t;
      t.groups_ = std::move(groups_);
      t.first_group_ = t.groups_.empty() ? nullptr : t.groups_[0].get();
      t.size_ = size_;
      return t;
    }

   private:
    std::vector<std::shared_ptr<const Group>> groups_;
    std::vector<Group*> owned_groups_;
    absl::InlinedVector<std::pair<int32_t, Chunk*>, 8> owned_chunks_;
    int32_t size_;
  };

  std::size_t AllocatedBytes() const {
    return groups_.capacity() * sizeof(std::shared_ptr<const Group>) +
           groups_.size() * sizeof(Group) +
           static_cast<std::size_t>((size_ + kChunkSize - 1) / kChunkSize) * sizeof(Chunk);
  }

 private:
  std::vector<std::shared_ptr<const Group>> groups_;
  const Group* first_group_ = nullptr;  // groups_[0], owned by it
  int32_t size_ = 0;
};

// name -> FrameId, persistent: 64 shards, each copied only when a frame in it is created or
// deleted.
class NameIndex {
 public:
  static constexpr int kShards = 64;
  using Shard = absl::flat_hash_map<std::string, FrameId>;

  NameIndex() {
    auto empty = std::make_shared<const Shard>();
    for (auto& s : shards_) s = empty;
  }
  static std::size_t ShardOf(absl::string_view name) {
    // A cheap, fixed mix of length and bytes (the shard maps hash again).
    uint64_t h = 1469598103934665603ull ^ name.size();
    for (char c : name) h = (h ^ static_cast<unsigned char>(c)) * 1099511628211ull;
    return static_cast<std::size_t>(h >> 58);  // top 6 bits: 64 shards
  }
  FrameId Find(absl::string_view name) const {
    const Shard& shard = *shards_[ShardOf(name)];
    auto it = shard.find(name);
    return it == shard.end() ? kNoFrame : it->second;
  }
  // Copy-on-write mutation of one shard (the caller owns this NameIndex copy).
  void Set(const std::string& name, FrameId id) { MutableShard(name)[name] = id; }
  void Erase(const std::string& name) { MutableShard(name).erase(name); }
  std::size_t AllocatedBytes() const;

 private:
  Shard& MutableShard(absl::string_view name) {
    const std::size_t s = ShardOf(name);
    if (owned_[s] == nullptr) {
      auto copy = std::make_shared<Shard>(*shards_[s]);
      owned_[s] = copy.get();
      shards_[s] = std::move(copy);
    }
    return *owned_[s];
  }

  std::array<std::shared_ptr<const Shard>, kShards> shards_;
  // Shards this copy has already copied (not shared with another NameIndex).
  std::array<Shard*, kShards> owned_{};

 public:
  // A copy shares every shard and owns none.
  NameIndex(const NameIndex& o) : shards_(o.shards_) {}
  NameIndex& operator=(const NameIndex&) = delete;
};

}  // namespace tree_internal
}  // namespace frametree

#endif  // FRAMETREE_CORE_FRAME_TREE_INTERNAL_H_
