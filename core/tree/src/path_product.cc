// The AVX2 form of the path product, chosen at run time when the CPU has it.
#include "internal/path_product.h"

#include <atomic>

#include "absl/base/attributes.h"
#include "frametree/core/dq_kernels.h"
#include "frametree/core/dual_quaternion.h"

// The vector kernels take and return vectors by value, always inlined into one AVX2 function:
// the warning that an AVX vector argument changes the calling convention does not apply.
#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wpsabi"
#endif

namespace frametree {
namespace tree_internal {

#if FRAMETREE_TREE_AVX2
namespace {

// The path product on kernels::vec, compiled for AVX2 and chosen at run time when the CPU has
// it.
struct VectorComposer {
  using Dq = kernels::vec::DualQuatV;
  ABSL_ATTRIBUTE_ALWAYS_INLINE static Dq Load(const DualQuaternion& q) {
    return kernels::vec::Load(q);
  }
  ABSL_ATTRIBUTE_ALWAYS_INLINE static DualQuaternion Store(const Dq& v) {
    return kernels::vec::Store<DualQuaternion>(v);
  }
  ABSL_ATTRIBUTE_ALWAYS_INLINE static Dq Mul(const Dq& p, const Dq& q) {
    return kernels::vec::DualProduct(p, q);
  }
};

}  // namespace

__attribute__((target("avx2"))) DualQuaternion ProductTopDownAvx2(const DualQuaternion* const* e,
                                                                  int n) {
  return ProductTopDownT<VectorComposer>(e, n);
}

// Whether to use the AVX2 form: the CPU has it (tests may turn it off, see
// tree_internal::UseVectorPathProduct).
std::atomic<bool> g_use_avx2{[] {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") != 0;
}()};
#endif

bool UseVectorPathProduct(bool on) {
#if FRAMETREE_TREE_AVX2
  static const bool kHaveAvx2 = g_use_avx2.load();
  g_use_avx2.store(on && kHaveAvx2);
  return on && kHaveAvx2;
#else
  (void)on;
  return false;
#endif
}

}  // namespace tree_internal
}  // namespace frametree
