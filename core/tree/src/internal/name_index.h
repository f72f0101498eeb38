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
  void Set(const std::string& name, FrameId id) { MutableShard(name)[name] = id; }
  void Erase(const std::string& name) { MutableShard(name).erase(name); }
  // Room for `frames` more names in all, spread evenly over the shards (a restore's one
  // sizing, instead of each shard rehashing as it grows).
  void Reserve(std::size_t frames) {
    for (std::size_t s = 0; s < kShards; ++s) {
      Shard& shard = MutableShard(s);
      shard.reserve(shard.size() + frames / kShards + frames / (4 * kShards) + 1);
    }
  }
  std::size_t AllocatedBytes() const;

 private:
  Shard& MutableShard(absl::string_view name) { return MutableShard(ShardOf(name)); }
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

 public:
  // A copy shares every shard and owns none.
  NameIndex(const NameIndex& o) : shards_(o.shards_) {}
  NameIndex& operator=(const NameIndex&) = delete;
};

}  // namespace tree_internal
}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_NAME_INDEX_H_
