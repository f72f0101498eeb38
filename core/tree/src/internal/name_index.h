// The persistent name -> FrameId index that snapshots share.
#ifndef FRAMETREE_TREE_INTERNAL_NAME_INDEX_H_
#define FRAMETREE_TREE_INTERNAL_NAME_INDEX_H_

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/string_view.h"
#include "frametree/core/frame_tree_types.h"
#include "internal/allocation_bytes.h"

namespace frametree {
namespace tree_internal {

// name -> FrameId, persistent: 4,096 shards in 64 groups of 64. Creating or deleting a frame
// copies the index's 64 group pointers, one group's 64 shard pointers and one shard (a
// 4,096th of the names: about 250 at a million frames), so the cost of a one-frame write
// hardly grows with the tree.
class NameIndex {
 public:
  static constexpr int kGroupBits = 6;
  static constexpr int kShardBits = 6;
  static constexpr std::size_t kGroups = std::size_t{1} << kGroupBits;
  static constexpr std::size_t kShardsPerGroup = std::size_t{1} << kShardBits;
  using Shard = absl::flat_hash_map<std::string, FrameId>;
  struct Group {
    std::array<std::shared_ptr<const Shard>, kShardsPerGroup> shards;
    std::array<std::size_t, kShardsPerGroup> string_bytes{};  // heap bytes of each one's names
    // Which shards the index that copied this group has copied in turn (meaningful only to
    // that index, while it is being written).
    std::array<bool, kShardsPerGroup> copied{};
  };

  NameIndex() {
    auto empty_shard = std::make_shared<const Shard>();
    auto empty = std::make_shared<Group>();
    for (auto& s : empty->shards) s = empty_shard;
    for (auto& g : groups_) g = empty;
  }
  // The group and the shard of a name: the top bits of a cheap, fixed hash of its length and
  // bytes (FNV-1a, then MurmurHash3's finalizer, so that names differing only in their last
  // characters spread over every shard; the shard maps hash again).
  static uint32_t ShardOf(absl::string_view name) {
    uint64_t h = 1469598103934665603ull ^ name.size();
    for (char c : name) h = (h ^ static_cast<unsigned char>(c)) * 1099511628211ull;
    h = (h ^ (h >> 33)) * 0xff51afd7ed558ccdull;
    h = (h ^ (h >> 33)) * 0xc4ceb9fe1a85ec53ull;
    h ^= h >> 33;
    return static_cast<uint32_t>(h >> (64 - kGroupBits - kShardBits));
  }
  FrameId Find(absl::string_view name) const {
    const uint32_t s = ShardOf(name);
    const Shard& shard = *groups_[s >> kShardBits]->shards[s & (kShardsPerGroup - 1)];
    auto it = shard.find(name);
    return it == shard.end() ? kNoFrame : it->second;
  }
  // Copy-on-write mutation of one shard (the caller owns this NameIndex copy).
  void Set(const std::string& name, FrameId id) {
    const uint32_t s = ShardOf(name);
    Group& group = MutableGroup(s >> kShardBits);
    auto [it, inserted] = MutableShard(group, s).try_emplace(name, id);
    if (inserted) {
      group.string_bytes[s & (kShardsPerGroup - 1)] += StringHeapBytes(it->first);
    } else {
      it->second = id;
    }
  }
  void Erase(const std::string& name) {
    const uint32_t s = ShardOf(name);
    Group& group = MutableGroup(s >> kShardBits);
    Shard& shard = MutableShard(group, s);
    auto it = shard.find(name);
    if (it == shard.end()) return;
    group.string_bytes[s & (kShardsPerGroup - 1)] -= StringHeapBytes(it->first);
    shard.erase(it);
  }
  std::size_t AllocatedBytes() const;
  // The bytes of this index that `next` (a copy of it, then changed) no longer shares: the
  // index object, and the groups and shards `next` copied. O(groups + copied groups' shards).
  std::size_t ReplacedBytes(const NameIndex& next) const {
    std::size_t bytes = SharedBlockBytes<NameIndex>();
    for (std::size_t g = 0; g < kGroups; ++g) {
      const Group& mine = *groups_[g];
      const Group& theirs = *next.groups_[g];
      if (&mine == &theirs) continue;
      // (Shards that never held a name are one empty map, shared; so is a group of them.)
      bool holds_names = false;
      for (std::size_t s = 0; s < kShardsPerGroup; ++s) {
        if (mine.shards[s]->capacity() == 0) continue;
        holds_names = true;
        if (mine.shards[s] != theirs.shards[s]) bytes += ShardBytes(mine, s);
      }
      if (holds_names) bytes += SharedBlockBytes<Group>();
    }
    return bytes;
  }

 private:
  // A shard's map, its slot array and its names' heap blocks.
  static std::size_t ShardBytes(const Group& group, std::size_t s) {
    return SharedBlockBytes<Shard>() +
           group.shards[s]->capacity() * (sizeof(Shard::value_type) + 1) + group.string_bytes[s];
  }
  Group& MutableGroup(std::size_t g) {
    if (owned_[g] == nullptr) {
      auto copy = std::make_shared<Group>(*groups_[g]);
      copy->copied.fill(false);
      owned_[g] = copy.get();
      groups_[g] = std::move(copy);
    }
    return *owned_[g];
  }
  Shard& MutableShard(Group& group, uint32_t s) {
    const std::size_t i = s & (kShardsPerGroup - 1);
    std::shared_ptr<const Shard>& slot = group.shards[i];
    if (!group.copied[i]) {
      slot = std::make_shared<Shard>(*slot);
      group.copied[i] = true;
    }
    // (This index made the shard, so it may write it.)
    return const_cast<Shard&>(*slot);
  }

  std::array<std::shared_ptr<const Group>, kGroups> groups_;
  // The groups this copy has already copied (not shared with another NameIndex).
  std::array<Group*, kGroups> owned_{};

 public:
  // A copy shares every group and owns none.
  NameIndex(const NameIndex& o) : groups_(o.groups_) {}
  NameIndex& operator=(const NameIndex&) = delete;
};

}  // namespace tree_internal
}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_NAME_INDEX_H_
