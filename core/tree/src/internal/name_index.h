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
  void Set(const std::string& name, FrameId id) {
    const std::size_t s = ShardOf(name);
    auto [it, inserted] = MutableShard(s).try_emplace(name, id);
    if (inserted) {
      string_bytes_[s] += StringHeapBytes(it->first);
    } else {
      it->second = id;
    }
  }
  void Erase(const std::string& name) {
    const std::size_t s = ShardOf(name);
    Shard& shard = MutableShard(s);
    auto it = shard.find(name);
    if (it == shard.end()) return;
    string_bytes_[s] -= StringHeapBytes(it->first);
    shard.erase(it);
  }
  std::size_t AllocatedBytes() const;
  // The bytes of this index that `next` (a copy of it, then changed) no longer shares: the
  // index object and the shards `next` copied. O(shards).
  std::size_t ReplacedBytes(const NameIndex& next) const {
    std::size_t bytes = SharedBlockBytes<NameIndex>();
    for (std::size_t s = 0; s < kShards; ++s) {
      if (next.shards_[s] != shards_[s]) bytes += ShardBytes(s);
    }
    return bytes;
  }

 private:
  // A shard's map, its slot array and its names' heap blocks (kept in string_bytes_).
  std::size_t ShardBytes(std::size_t s) const {
    return SharedBlockBytes<Shard>() + shards_[s]->capacity() * (sizeof(Shard::value_type) + 1) +
           string_bytes_[s];
  }
  Shard& MutableShard(std::size_t s) {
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
  std::array<std::size_t, kShards> string_bytes_{};  // heap bytes of each shard's names

 public:
  // A copy shares every shard and owns none.
  NameIndex(const NameIndex& o) : shards_(o.shards_), string_bytes_(o.string_bytes_) {}
  NameIndex& operator=(const NameIndex&) = delete;
};

}  // namespace tree_internal
}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_NAME_INDEX_H_
