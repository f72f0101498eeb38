// The copy-on-write table of frame nodes that snapshots share.
#ifndef FRAMETREE_TREE_INTERNAL_PERSISTENT_TABLE_H_
#define FRAMETREE_TREE_INTERNAL_PERSISTENT_TABLE_H_

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "absl/container/inlined_vector.h"
#include "frametree/core/frame_tree_types.h"
#include "internal/allocation_bytes.h"

namespace frametree {
namespace tree_internal {

// A persistent (copy-on-write) array of T indexed by FrameId: groups of chunks of items. A
// writer copies only the group and chunk it changes, so a commit costs O(chunk + group +
// frames / items per group) pointer copies, and a read is three dependent loads.
template <typename T>
class PersistentTable {
 public:
  static constexpr int kChunkBits = 3;  // 8 items per chunk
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
  // Whether both are the same table (a copy of one another, no write between).
  bool SharesWith(const PersistentTable& o) const { return groups_ == o.groups_; }
  const T& operator[](FrameId i) const {
    // The first group is cached: for trees of up to 256 frames a read is two dependent loads.
    const Group* group =
        i < kItemsPerGroup ? first_group_ : (*groups_)[i >> (kChunkBits + kGroupBits)].get();
    return group->chunks[(i >> kChunkBits) & (kGroupSize - 1)]->items[i & (kChunkSize - 1)];
  }

  // Accumulates the changes of one write on top of a base table.
  class Builder {
   public:
    explicit Builder(const PersistentTable& base)
        : groups_(base.groups_ ? *base.groups_ : std::vector<std::shared_ptr<const Group>>()),
          owned_groups_(groups_.size(), nullptr),
          base_groups_(groups_.size()),
          base_vector_bytes_(base.groups_ ? VectorBlockBytes(*base.groups_) : 0),
          size_(base.size_) {}
    // (owned_groups_ is inline for trees of up to 4 groups: no allocation for it.)

    int32_t size() const { return size_; }
    const T& Get(FrameId i) const {
      return groups_[i >> (kChunkBits + kGroupBits)]
          ->chunks[(i >> kChunkBits) & (kGroupSize - 1)]
          ->items[i & (kChunkSize - 1)];
    }
    // A writable item, copying its chunk and group on first use; `on_copy(T&)` is called on
    // every item of a chunk when this builder copies it (before any change).
    template <typename OnCopy>
    T& Mutable(FrameId i, OnCopy on_copy) {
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
      for (const OwnedChunk& owned : owned_chunks_) {
        if (owned.key == chunk_key) {
          chunk = owned.chunk;
          break;
        }
      }
      if (chunk == nullptr) {
        std::shared_ptr<const Chunk>& slot = group->chunks[chunk_key & (kGroupSize - 1)];
        auto copy = slot ? std::make_shared<Chunk>(*slot) : std::make_shared<Chunk>();
        chunk = copy.get();
        for (T& item : chunk->items) on_copy(item);
        // (The base chunk stays alive with the base table, which outlives the builder.)
        owned_chunks_.push_back(OwnedChunk{chunk_key, chunk, slot.get()});
        slot = std::move(copy);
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
      for (OwnedChunk& owned : owned_chunks_) {
        for (T& item : owned.chunk->items) fn(item);
      }
    }
    // The bytes of the base table that the built one no longer shares: its group list, the
    // groups and chunks this builder copied, and `item_bytes(old, now)` for every item of a
    // copied chunk. O(copied chunks and groups).
    template <typename ItemBytes>
    std::size_t ReplacedBytes(ItemBytes item_bytes) const {
      std::size_t bytes = base_vector_bytes_;
      for (std::size_t g = 0; g < base_groups_; ++g) {
        if (owned_groups_[g] != nullptr) bytes += SharedBlockBytes<Group>();
      }
      for (const OwnedChunk& owned : owned_chunks_) {
        if (owned.base == nullptr) continue;  // a new chunk replaced nothing
        bytes += SharedBlockBytes<Chunk>();
        for (int32_t k = 0; k < kChunkSize; ++k) {
          bytes += item_bytes(owned.base->items[k], owned.chunk->items[k]);
        }
      }
      return bytes;
    }
    PersistentTable Build() && {
      PersistentTable t;
      t.first_group_ = groups_.empty() ? nullptr : groups_[0].get();
      t.groups_ =
          std::make_shared<const std::vector<std::shared_ptr<const Group>>>(std::move(groups_));
      t.size_ = size_;
      return t;
    }

   private:
    struct OwnedChunk {
      int32_t key;
      Chunk* chunk;
      const Chunk* base;  // the chunk it copies (nullptr for a new one)
    };
    std::vector<std::shared_ptr<const Group>> groups_;
    absl::InlinedVector<Group*, 4> owned_groups_;
    absl::InlinedVector<OwnedChunk, 8> owned_chunks_;
    std::size_t base_groups_;
    std::size_t base_vector_bytes_;
    int32_t size_;
  };

  // The group list's block and its array.
  static std::size_t VectorBlockBytes(const std::vector<std::shared_ptr<const Group>>& v) {
    return SharedBlockBytes<std::vector<std::shared_ptr<const Group>>>() + VectorHeapBytes(v);
  }

  std::size_t AllocatedBytes() const {
    if (!groups_) return 0;
    return groups_->capacity() * sizeof(std::shared_ptr<const Group>) +
           groups_->size() * sizeof(Group) +
           static_cast<std::size_t>((size_ + kChunkSize - 1) / kChunkSize) * sizeof(Chunk);
  }

 private:
  // Shared by the snapshots of revisions that changed no frame node (a copy is one count).
  std::shared_ptr<const std::vector<std::shared_ptr<const Group>>> groups_;
  const Group* first_group_ = nullptr;  // (*groups_)[0], owned by it
  int32_t size_ = 0;
};

}  // namespace tree_internal
}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_PERSISTENT_TABLE_H_
