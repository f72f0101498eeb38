// Implementation details of the frame tree's immutable snapshots. Not part of the API: use
// frame_tree.h. Kept in a header so the snapshot's hot lookup path can be inlined.
#ifndef FRAMETREE_CORE_FRAME_TREE_INTERNAL_H_
#define FRAMETREE_CORE_FRAME_TREE_INTERNAL_H_

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <new>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/container/inlined_vector.h"
#include "absl/strings/string_view.h"
#include "frametree/core/frame_tree_types.h"
#include "frametree/core/rigid_transform.h"

// Keeps a copy loop a loop: neither compiler may turn it into a call to memcpy (GCC's and
// Clang's spellings of it differ).
#if defined(__clang__)
#define FRAMETREE_TREE_NO_MEMCPY_IDIOM __attribute__((no_builtin("memcpy")))
#else
#define FRAMETREE_TREE_NO_MEMCPY_IDIOM __attribute__((optimize("no-tree-loop-distribute-patterns")))
#endif

namespace frametree {

using FrameId = int32_t;
inline constexpr FrameId kNoFrame = -1;

namespace tree_internal {

class SampleBuffer;

// A counted reference to a SampleBuffer (the count lives in the buffer's own allocation, so a
// buffer is one heap block, and a reference is one pointer).
class SampleRef {
 public:
  SampleRef() = default;
  SampleRef(const SampleRef& o) noexcept : p_(o.p_) { Retain(); }
  SampleRef(SampleRef&& o) noexcept : p_(o.p_) { o.p_ = nullptr; }
  SampleRef& operator=(const SampleRef& o) noexcept {
    SampleRef copy(o);
    std::swap(p_, copy.p_);
    return *this;
  }
  SampleRef& operator=(SampleRef&& o) noexcept {
    std::swap(p_, o.p_);
    return *this;
  }
  ~SampleRef() { Release(); }

  SampleBuffer* get() const { return p_; }
  SampleBuffer* operator->() const { return p_; }
  explicit operator bool() const { return p_ != nullptr; }

 private:
  friend class SampleBuffer;
  explicit SampleRef(SampleBuffer* p) : p_(p) {}  // adopts the creator's count
  inline void Retain() const;
  inline void Release();
  SampleBuffer* p_ = nullptr;
};

// Contiguous sample storage of one dynamic edge, shared by the snapshots that see it: one
// heap block holding the header, the poses, the stamps, the commit times and the revision tags
// (separate arrays: binary search touches only stamps). The capacity is fixed at creation.
// Only the (single) writer appends, and only past every published view's end; each slot is
// tagged with the revision that appended it, so a snapshot sees the slots of its node's view
// [begin, end) plus the slots after `end` whose tag is <= its revision (see
// Snapshot's ResolveHistory): a commit that only appends samples shares every node with the
// revision before it. The slots below the published size() never change while a snapshot that
// can see them exists; readers need no lock.
class SampleBuffer {
 public:
  static SampleRef Create(uint32_t capacity, int64_t base_revision) {
    void* block = ::operator new(BlockBytes(capacity));
    return SampleRef(new (block) SampleBuffer(capacity, base_revision));
  }
  SampleBuffer(const SampleBuffer&) = delete;
  SampleBuffer& operator=(const SampleBuffer&) = delete;

  uint32_t capacity() const { return capacity_; }
  // The number of slots written (published with release; the writer's own view).
  uint32_t size() const { return size_.load(std::memory_order_acquire); }
  // Whether a slot can carry the tag `revision` (tags are 32-bit offsets from the base).
  bool CanTag(int64_t revision) const {
    return revision >= base_revision_ &&
           static_cast<uint64_t>(revision - base_revision_) <= 0xffffffffull;
  }
  // Writer only. Preconditions: size() < capacity(), CanTag(revision).
  void Append(TimeNs stamp, const RigidTransform& X_PC, int64_t revision, TimeNs arrival) {
    const uint32_t i = size_.load(std::memory_order_relaxed);
    new (&mutable_poses()[i]) RigidTransform(X_PC);
    mutable_stamps()[i] = stamp;
    mutable_arrivals()[i] = arrival;
    tags()[i].store(static_cast<uint32_t>(revision - base_revision_), std::memory_order_relaxed);
    size_.store(i + 1, std::memory_order_release);
  }
  // Writer only, on a new buffer: appends the slots [from, from + n) of `src`, tagged with
  // this buffer's base revision. Precondition: size() + n <= capacity().
  void AppendCopies(const SampleBuffer& src, uint32_t from, uint32_t n) {
    const uint32_t i = size_.load(std::memory_order_relaxed);
    CopyWords(reinterpret_cast<Word*>(&mutable_poses()[i]),
              reinterpret_cast<const Word*>(&src.poses()[from]),
              n * (sizeof(RigidTransform) / sizeof(uint64_t)));
    CopyWords(reinterpret_cast<Word*>(&mutable_stamps()[i]),
              reinterpret_cast<const Word*>(&src.stamps()[from]), n);
    CopyWords(reinterpret_cast<Word*>(&mutable_arrivals()[i]),
              reinterpret_cast<const Word*>(&src.arrivals()[from]), n);
    size_.store(i + n, std::memory_order_release);  // (the new slots' tags are 0: the base)
  }
  // Writer only: forgets the slots from `n` on (appended by staged revisions that were
  // discarded; no published snapshot can see them, their tags are above its revision).
  void Truncate(uint32_t n) { size_.store(n, std::memory_order_release); }

  const TimeNs* stamps() const { return reinterpret_cast<const TimeNs*>(poses() + capacity_); }
  const RigidTransform* poses() const {
    return reinterpret_cast<const RigidTransform*>(reinterpret_cast<const char*>(this) +
                                                   kPosesOffset);
  }
  // The commit time of the batch that wrote each slot.
  const TimeNs* arrivals() const { return stamps() + capacity_; }
  // The revision that wrote slot i.
  int64_t revision(uint32_t i) const {
    return base_revision_ + tags()[i].load(std::memory_order_relaxed);
  }
  std::size_t AllocatedBytes() const { return BlockBytes(capacity_); }

 private:
  friend class SampleRef;
  using Tag = std::atomic<uint32_t>;
  static_assert(std::is_trivially_destructible_v<RigidTransform>);
  static_assert(alignof(RigidTransform) <= 16 && alignof(TimeNs) <= alignof(RigidTransform));
  static_assert(sizeof(Tag) == 4 && std::is_trivially_destructible_v<Tag>);
  static constexpr std::size_t kPosesOffset = 32;  // after the header, 16-byte aligned
  static std::size_t BlockBytes(uint32_t capacity) {
    return kPosesOffset + static_cast<std::size_t>(capacity) *
                              (sizeof(RigidTransform) + 2 * sizeof(TimeNs) + sizeof(Tag));
  }
  SampleBuffer(uint32_t capacity, int64_t base_revision)
      : capacity_(capacity), base_revision_(base_revision) {
    for (uint32_t i = 0; i < capacity; ++i) new (&tags()[i]) Tag(0);
  }
  // A plain word loop (vectorised) rather than memcpy, whose `rep movsb` for large blocks is
  // fast but counts one instruction per byte under callgrind, hiding the rest of a profile.
  typedef uint64_t Word __attribute__((may_alias));
  static_assert(sizeof(RigidTransform) % sizeof(Word) == 0 && sizeof(TimeNs) == sizeof(Word));
  FRAMETREE_TREE_NO_MEMCPY_IDIOM static void CopyWords(Word* to, const Word* from, std::size_t n) {
    for (std::size_t k = 0; k < n; ++k) to[k] = from[k];
  }
  RigidTransform* mutable_poses() {
    return reinterpret_cast<RigidTransform*>(reinterpret_cast<char*>(this) + kPosesOffset);
  }
  TimeNs* mutable_stamps() { return reinterpret_cast<TimeNs*>(mutable_poses() + capacity_); }
  TimeNs* mutable_arrivals() { return mutable_stamps() + capacity_; }
  Tag* tags() const { return reinterpret_cast<Tag*>(const_cast<TimeNs*>(arrivals() + capacity_)); }

  std::atomic<uint32_t> refs_{1};
  uint32_t capacity_;
  std::atomic<uint32_t> size_{0};
  int64_t base_revision_;
};
static_assert(sizeof(SampleBuffer) <= 32);

inline void SampleRef::Retain() const {
  if (p_ != nullptr) p_->refs_.fetch_add(1, std::memory_order_relaxed);
}
inline void SampleRef::Release() {
  if (p_ != nullptr && p_->refs_.fetch_sub(1, std::memory_order_acq_rel) == 1) {
    p_->~SampleBuffer();
    ::operator delete(static_cast<void*>(p_));
  }
  p_ = nullptr;
}

// The samples [begin, end) of a buffer, oldest first, as of the revision that built the node
// (later appends tagged with their revision follow `end`; a writer first brings the view up
// to date, see TreeWriter::Normalize).
struct HistoryView {
  SampleRef buffer;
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
  // The pose a latest lookup uses: a static frame's X_PC, or a dynamic frame's newest sample
  // in `history` (nullptr when its history is empty) and its stamp, so the walk reads one node
  // per edge (and the buffer's size, to see appends made after the node was built).
  // Derived: set by TreeWriter::Finish for every node the write touched (see
  // PersistentTable::Builder::ForEachOwned).
  const RigidTransform* newest_pose = nullptr;
  TimeNs newest_stamp = 0;
  SampleRef static_pose;  // static frames: X_PC, in a one-slot buffer (keeps the node small)
  HistoryView history;    // dynamic frames
  int64_t modified_revision = 0;
  TimeNs last_arrival_ns = 0;
  std::shared_ptr<const FrameInfo> info;

  // A static frame's X_PC (the identity if none was set).
  const RigidTransform& static_X_PC() const {
    static const RigidTransform kIdentity = RigidTransform::Identity();
    return static_pose ? static_pose->poses()[0] : kIdentity;
  }
  void set_static_X_PC(const RigidTransform& X_PC) {
    static_pose = SampleBuffer::Create(1, 0);
    static_pose->Append(0, X_PC, 0, 0);
  }
};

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
        for (T& item : chunk->items) on_copy(item);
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
      t.first_group_ = groups_.empty() ? nullptr : groups_[0].get();
      t.groups_ =
          std::make_shared<const std::vector<std::shared_ptr<const Group>>>(std::move(groups_));
      t.size_ = size_;
      return t;
    }

   private:
    std::vector<std::shared_ptr<const Group>> groups_;
    absl::InlinedVector<Group*, 4> owned_groups_;
    absl::InlinedVector<std::pair<int32_t, Chunk*>, 8> owned_chunks_;
    int32_t size_;
  };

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

// For tests: whether lookups compose paths with the AVX2 form (the default when the CPU has
// it) or the scalar form; returns whether the AVX2 form is now in use. Both must give the same
// bits.
bool UseVectorPathProduct(bool on);

}  // namespace tree_internal
}  // namespace frametree

#endif  // FRAMETREE_CORE_FRAME_TREE_INTERNAL_H_
