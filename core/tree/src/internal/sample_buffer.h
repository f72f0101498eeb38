// The sample storage of dynamic edges: one heap block per buffer, shared by the snapshots that
// see it, appended to by the single writer without a lock.
#ifndef FRAMETREE_TREE_INTERNAL_SAMPLE_BUFFER_H_
#define FRAMETREE_TREE_INTERNAL_SAMPLE_BUFFER_H_

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <new>
#include <type_traits>
#include <utility>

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
  // A plain word loop (vectorised) rather than memcpy: a large memcpy becomes `rep movsb`,
  // whose per-byte steps would swamp instruction-count profiles of the writer.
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

}  // namespace tree_internal
}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_SAMPLE_BUFFER_H_
