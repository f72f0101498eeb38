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

// A persistent (copy-on-write) array of T indexed by FrameId: supers of groups of chunks of
// items. A writer copies only the super, group and chunk it changes and the list of supers
// (one per 16,384 items), so a one-item commit costs about 100 pointer copies up to a million
// items. A read is two dependent loads in the first 256 items, three in the first 16,384, five
// beyond.
template <typename T>
class PersistentTable {
 public:
  static constexpr int kChunkBits = 3;  // 8 items per chunk
  static constexpr int kGroupBits = 5;  // 32 chunks per group
  static constexpr int kSuperBits = 6;  // 64 groups per super
  static constexpr int32_t kChunkSize = 1 << kChunkBits;
  static constexpr int32_t kGroupSize = 1 << kGroupBits;
  static constexpr int32_t kSuperSize = 1 << kSuperBits;
  static constexpr int kGroupShift = kChunkBits + kGroupBits;
  static constexpr int kSuperShift = kGroupShift + kSuperBits;
  static constexpr int32_t kItemsPerGroup = 1 << kGroupShift;
  static constexpr int32_t kItemsPerSuper = 1 << kSuperShift;

  struct Chunk {
    std::array<T, kChunkSize> items;
  };
  struct Group {
    std::array<std::shared_ptr<const Chunk>, kGroupSize> chunks;
  };
  struct Super {
    std::array<std::shared_ptr<const Group>, kSuperSize> groups;
  };
  using Supers = std::vector<std::shared_ptr<const Super>>;

  int32_t size() const { return size_; }
  // Whether both are the same table (a copy of one another, no write between).
  bool SharesWith(const PersistentTable& o) const { return supers_ == o.supers_; }
  const T& operator[](FrameId i) const {
    // The first group and super are cached.
    const Group* group;
    if (i < kItemsPerGroup) {
      group = first_group_;
    } else {
      const Super* super = i < kItemsPerSuper ? first_super_ : (*supers_)[i >> kSuperShift].get();
      group = super->groups[(i >> kGroupShift) & (kSuperSize - 1)].get();
    }
    return group->chunks[(i >> kChunkBits) & (kGroupSize - 1)]->items[i & (kChunkSize - 1)];
  }

  // Accumulates the changes of one write on top of a base table.
  class Builder {
   public:
    explicit Builder(const PersistentTable& base)
        : supers_(base.supers_ ? *base.supers_ : Supers()),
          owned_super_(supers_.size(), 0),
          base_supers_(supers_.size()),
          base_vector_bytes_(base.supers_ ? VectorBlockBytes(*base.supers_) : 0),
          group_count_(base.group_count_),
          size_(base.size_) {}
    // (owned_super_ is inline for tables of up to 65,536 items: no allocation for it.)

    int32_t size() const { return size_; }
    const T& Get(FrameId i) const {
      return supers_[i >> kSuperShift]
          ->groups[(i >> kGroupShift) & (kSuperSize - 1)]
          ->chunks[(i >> kChunkBits) & (kGroupSize - 1)]
          ->items[i & (kChunkSize - 1)];
    }
    // A writable item, copying its chunk, group and super on first use; `on_copy(T&)` is
    // called on every item of a chunk when this builder copies it (before any change).
    template <typename OnCopy>
    T& Mutable(FrameId i, OnCopy on_copy) {
      OwnedGroup& group = MutableGroup(i >> kGroupShift);
      int32_t& c = group.chunks[(i >> kChunkBits) & (kGroupSize - 1)];
      if (c == 0) {
        std::shared_ptr<const Chunk>& slot =
            group.group->chunks[(i >> kChunkBits) & (kGroupSize - 1)];
        auto copy = slot ? std::make_shared<Chunk>(*slot) : std::make_shared<Chunk>();
        for (T& item : copy->items) on_copy(item);
        // (The base chunk stays alive with the base table, which outlives the builder.)
        owned_chunks_.push_back(OwnedChunk{copy.get(), slot.get(), i & ~(kChunkSize - 1)});
        slot = std::move(copy);
        c = static_cast<int32_t>(owned_chunks_.size());
      }
      return owned_chunks_[c - 1].chunk->items[i & (kChunkSize - 1)];
    }
    // Appends a default item and returns its index.
    FrameId Grow() {
      const FrameId i = size_++;
      if (i >= group_count_ * kItemsPerGroup) {
        // A new group (in a new super when the last is full), owned by this builder.
        const int32_t g = group_count_++;
        if (static_cast<std::size_t>(g >> kSuperBits) >= supers_.size()) {
          supers_.push_back(std::make_shared<const Super>());
          owned_super_.push_back(0);
        }
        OwnedSuper& super = MutableSuper(g >> kSuperBits);
        auto group = std::make_shared<Group>();
        owned_groups_.push_back(OwnedGroup{group.get(), nullptr, {}});
        super.groups[g & (kSuperSize - 1)] = static_cast<int32_t>(owned_groups_.size());
        super.super->groups[g & (kSuperSize - 1)] = std::move(group);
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
    // Calls fn(index, old, now) on every item of the chunks this builder copied: `old` is the
    // base table's item (nullptr where the chunk is new), `now` this builder's.
    template <typename Fn>
    void ForEachOwnedWithBase(Fn fn) const {
      for (const OwnedChunk& owned : owned_chunks_) {
        for (int32_t k = 0; k < kChunkSize; ++k) {
          fn(owned.first + k, owned.base == nullptr ? nullptr : &owned.base->items[k],
             owned.chunk->items[k]);
        }
      }
    }
    // The bytes of the base table that the built one no longer shares: its list of supers, the
    // supers, groups and chunks this builder copied, and `item_bytes(old, now)` for every item
    // of a copied chunk. O(copied chunks, groups and supers).
    template <typename ItemBytes>
    std::size_t ReplacedBytes(ItemBytes item_bytes) const {
      std::size_t bytes = base_vector_bytes_;
      for (std::size_t s = 0; s < base_supers_; ++s) {
        if (owned_super_[s] != 0) bytes += SharedBlockBytes<Super>();
      }
      for (const OwnedGroup& owned : owned_groups_) {
        if (owned.base != nullptr) bytes += SharedBlockBytes<Group>();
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
      t.supers_ = std::make_shared<const Supers>(std::move(supers_));
      t.first_super_ = t.supers_->empty() ? nullptr : (*t.supers_)[0].get();
      t.first_group_ = t.first_super_ == nullptr ? nullptr : t.first_super_->groups[0].get();
      t.group_count_ = group_count_;
      t.size_ = size_;
      return t;
    }

   private:
    // What this builder copied, each copy with the one it replaced (nullptr for a new one).
    // Indices are 1-based positions in owned_supers_ / owned_groups_ / owned_chunks_, 0 for
    // not copied yet.
    struct OwnedSuper {
      Super* super;
      std::array<int32_t, kSuperSize> groups;
    };
    struct OwnedGroup {
      Group* group;
      const Group* base;
      std::array<int32_t, kGroupSize> chunks;
    };
    struct OwnedChunk {
      Chunk* chunk;
      const Chunk* base;
      FrameId first;  // the index of its first item
    };

    OwnedSuper& MutableSuper(std::size_t s) {
      if (owned_super_[s] == 0) {
        auto copy = std::make_shared<Super>(*supers_[s]);
        owned_supers_.push_back(OwnedSuper{copy.get(), {}});
        owned_super_[s] = static_cast<int32_t>(owned_supers_.size());
        supers_[s] = std::move(copy);
      }
      return owned_supers_[owned_super_[s] - 1];
    }
    OwnedGroup& MutableGroup(int32_t g) {
      OwnedSuper& super = MutableSuper(static_cast<std::size_t>(g >> kSuperBits));
      int32_t& index = super.groups[g & (kSuperSize - 1)];
      if (index == 0) {
        std::shared_ptr<const Group>& slot = super.super->groups[g & (kSuperSize - 1)];
        auto copy = std::make_shared<Group>(*slot);
        owned_groups_.push_back(OwnedGroup{copy.get(), slot.get(), {}});
        slot = std::move(copy);
        index = static_cast<int32_t>(owned_groups_.size());
      }
      return owned_groups_[index - 1];
    }

    Supers supers_;
    absl::InlinedVector<int32_t, 4> owned_super_;  // by super: 1 + its index in owned_supers_
    absl::InlinedVector<OwnedSuper, 1> owned_supers_;
    absl::InlinedVector<OwnedGroup, 2> owned_groups_;
    absl::InlinedVector<OwnedChunk, 8> owned_chunks_;
    std::size_t base_supers_;
    std::size_t base_vector_bytes_;
    int32_t group_count_;
    int32_t size_;
  };

  // The list of supers' block and its array.
  static std::size_t VectorBlockBytes(const Supers& v) {
    return SharedBlockBytes<Supers>() + VectorHeapBytes(v);
  }

  std::size_t AllocatedBytes() const {
    if (!supers_) return 0;
    return VectorBlockBytes(*supers_) + supers_->size() * sizeof(Super) +
           static_cast<std::size_t>(group_count_) * sizeof(Group) +
           static_cast<std::size_t>((size_ + kChunkSize - 1) / kChunkSize) * sizeof(Chunk);
  }

 private:
  // Shared by the snapshots of revisions that changed no frame node (a copy is one count).
  std::shared_ptr<const Supers> supers_;
  const Super* first_super_ = nullptr;  // (*supers_)[0], owned by it
  const Group* first_group_ = nullptr;  // first_super_->groups[0], owned by it
  int32_t group_count_ = 0;
  int32_t size_ = 0;
};

}  // namespace tree_internal
}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_PERSISTENT_TABLE_H_
