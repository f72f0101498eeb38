// Heap bytes of one allocation, as the memory estimates count them (capacities plus malloc's
// overhead; see retained_bytes.h).
#ifndef FRAMETREE_TREE_INTERNAL_ALLOCATION_BYTES_H_
#define FRAMETREE_TREE_INTERNAL_ALLOCATION_BYTES_H_

#include <cstddef>
#include <string>

namespace frametree {
namespace tree_internal {

// malloc's header and rounding of one allocation (glibc: 8 to 16 bytes).
inline constexpr std::size_t kAllocationOverhead = 16;

// One std::make_shared<T> block: the object, the control block and malloc's overhead.
template <typename T>
constexpr std::size_t SharedBlockBytes() {
  return sizeof(T) + 16 + kAllocationOverhead;
}

// The heap block of a string (none while it fits the small-string buffer).
inline std::size_t StringHeapBytes(const std::string& s) {
  return s.capacity() > 15 ? s.capacity() + 1 + kAllocationOverhead : 0;
}

// The heap array of a vector.
template <typename V>
std::size_t VectorHeapBytes(const V& v) {
  return v.capacity() == 0 ? 0
                           : v.capacity() * sizeof(typename V::value_type) + kAllocationOverhead;
}

}  // namespace tree_internal
}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_ALLOCATION_BYTES_H_
