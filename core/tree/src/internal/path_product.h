// The composition of the edge values of a path, in a scalar and an AVX2 form that round alike.
#ifndef FRAMETREE_TREE_INTERNAL_PATH_PRODUCT_H_
#define FRAMETREE_TREE_INTERNAL_PATH_PRODUCT_H_

#include <atomic>

#include "absl/base/attributes.h"
#include "frametree/core/dq_kernels.h"
#include "frametree/core/dual_quaternion.h"

namespace frametree {
namespace tree_internal {

// The product of a path's edge values, written once over a "composer" that says how a dual
// quaternion is held and multiplied: ScalarComposer (any CPU) or VectorComposer (AVX2,
// path_product.cc), both through kernels::DualProduct's two forms, which round alike: a
// lookup's answer depends neither on the CPU nor on which lookup path took it.
struct ScalarComposer {
  using Dq = DualQuaternion;
  static Dq Load(const DualQuaternion& q) { return q; }
  static DualQuaternion Store(const Dq& q) { return q; }
  ABSL_ATTRIBUTE_ALWAYS_INLINE static Dq Mul(const Dq& p, const Dq& q) {
    return kernels::DualProduct(p, q);
  }
};

// e[n-1] * ... * e[1] * e[0] (the edges collected walking up, so the product runs from the
// top of the path down). Four chains over contiguous runs hide each product's latency.
template <typename C>
ABSL_ATTRIBUTE_ALWAYS_INLINE inline DualQuaternion ProductTopDownT(const DualQuaternion* const* e,
                                                                   int n) {
  using Dq = typename C::Dq;
  if (n == 0) return DualQuaternion::Identity();
  if (n < 8) {
    Dq acc = C::Load(*e[0]);
    for (int i = 1; i < n; ++i) acc = C::Mul(C::Load(*e[i]), acc);
    return C::Store(acc);
  }
  // Runs [0, q), [q, 2q), [2q, 3q), [3q, n).
  const int q = n / 4;
  Dq c0 = C::Load(*e[0]), c1 = C::Load(*e[q]), c2 = C::Load(*e[2 * q]), c3 = C::Load(*e[3 * q]);
  for (int i = 1; i < q; ++i) {
    c0 = C::Mul(C::Load(*e[i]), c0);
    c1 = C::Mul(C::Load(*e[q + i]), c1);
    c2 = C::Mul(C::Load(*e[2 * q + i]), c2);
    c3 = C::Mul(C::Load(*e[3 * q + i]), c3);
  }
  for (int i = 4 * q; i < n; ++i) c3 = C::Mul(C::Load(*e[i]), c3);
  return C::Store(C::Mul(C::Mul(c3, c2), C::Mul(c1, c0)));
}

inline DualQuaternion ProductTopDownScalar(const DualQuaternion* const* e, int n) {
  return ProductTopDownT<ScalarComposer>(e, n);
}

#if defined(__x86_64__) && defined(__GNUC__)
#define FRAMETREE_TREE_AVX2 1
#else
#define FRAMETREE_TREE_AVX2 0
#endif

#if FRAMETREE_TREE_AVX2
// The same product with 4-double vectors, compiled for AVX2 (path_product.cc).
DualQuaternion ProductTopDownAvx2(const DualQuaternion* const* e, int n);
// Whether to use it: the CPU has AVX2 (tests may turn it off, see UseVectorPathProduct).
extern std::atomic<bool> g_use_avx2;
#endif

// e[n-1] * ... * e[0] in the form the CPU and the tests chose (an ordinary branch on a flag set
// once, not an ifunc, so it is safe under the sanitizers too).
inline DualQuaternion ProductTopDown(const DualQuaternion* const* e, int n) {
#if FRAMETREE_TREE_AVX2
  if (g_use_avx2.load(std::memory_order_relaxed)) return ProductTopDownAvx2(e, n);
#endif
  return ProductTopDownScalar(e, n);
}

// For tests: whether lookups compose paths with the AVX2 form (the default when the CPU has
// it) or the scalar form; returns whether the AVX2 form is now in use. Both must give the same
// bits.
bool UseVectorPathProduct(bool on);

}  // namespace tree_internal
}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_PATH_PRODUCT_H_
