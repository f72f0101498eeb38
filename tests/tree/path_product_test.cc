// The path product's AVX2 form against its scalar form, bit for bit (path_product.cc).
#include "internal/path_product.h"

#include <cmath>
#include <cstring>
#include <random>
#include <utility>
#include <vector>

#include "frametree/core/dual_quaternion.h"
#include "frametree/core/quaternion.h"
#include "frametree/core/rigid_transform.h"
#include "gtest/gtest.h"

namespace frametree {
namespace {

using tree_internal::ProductTopDownScalar;

bool SameBits(const DualQuaternion& a, const DualQuaternion& b) {
  return std::memcmp(&a, &b, sizeof(DualQuaternion)) == 0;
}

// Random unit dual quaternions (as edges are) and, every fourth chain, general ones with
// components over many magnitudes, so that any change in the order of the operations shows.
std::vector<DualQuaternion> RandomChain(std::mt19937_64& rng, int n, bool unit) {
  std::normal_distribution<double> g(0, 1);
  std::uniform_int_distribution<int> e(-20, 20);
  std::vector<DualQuaternion> out;
  for (int i = 0; i < n; ++i) {
    if (unit) {
      out.push_back(RigidTransform::FromRotationTranslation(
                        Quaternion(g(rng), g(rng), g(rng), g(rng)).Normalized(),
                        Vector3(g(rng), g(rng), g(rng)))
                        .dual_quaternion());
    } else {
      const auto c = [&] { return std::ldexp(g(rng), e(rng)); };
      out.push_back(DualQuaternion(Quaternion(c(), c(), c(), c()), Quaternion(c(), c(), c(), c())));
    }
  }
  return out;
}

// e[n-1] * ... * e[0], one product at a time with operator*: the reference the four-chain
// product must equal up to the order of its products (it reassociates), so near, not equal.
DualQuaternion Sequential(const std::vector<DualQuaternion>& e) {
  DualQuaternion acc = DualQuaternion::Identity();
  for (const DualQuaternion& q : e) acc = q * acc;
  return acc;
}

TEST(PathProduct, VectorFormGivesTheScalarBits) {
#if FRAMETREE_TREE_AVX2
  __builtin_cpu_init();
  if (!__builtin_cpu_supports("avx2")) {
    // Without AVX2 every lookup takes the scalar form.
    EXPECT_FALSE(tree_internal::UseVectorPathProduct(true));
    return;
  }
  ASSERT_TRUE(tree_internal::UseVectorPathProduct(true));
  std::mt19937_64 rng(21);
  for (int round = 0; round < 40; ++round) {
    for (int n = 0; n <= 70; ++n) {
      const std::vector<DualQuaternion> e = RandomChain(rng, n, round % 4 != 3);
      std::vector<const DualQuaternion*> p;
      for (const DualQuaternion& q : e) p.push_back(&q);
      const DualQuaternion scalar = ProductTopDownScalar(p.data(), n);
      const DualQuaternion vector = tree_internal::ProductTopDownAvx2(p.data(), n);
      ASSERT_TRUE(SameBits(scalar, vector)) << "n = " << n << ", round " << round;
    }
  }
#else
  // No vector form here: every lookup takes the scalar form.
  EXPECT_FALSE(tree_internal::UseVectorPathProduct(true));
#endif
}

TEST(PathProduct, IsTheProductTopDown) {
  std::mt19937_64 rng(22);
  for (int n = 0; n <= 70; ++n) {
    const std::vector<DualQuaternion> e = RandomChain(rng, n, true);
    std::vector<const DualQuaternion*> p;
    for (const DualQuaternion& q : e) p.push_back(&q);
    const DualQuaternion got = ProductTopDownScalar(p.data(), n);
    const DualQuaternion want = Sequential(e);
    for (const auto& [x, y] :
         {std::pair{got.real(), want.real()}, std::pair{got.dual(), want.dual()}}) {
      EXPECT_NEAR(x.w(), y.w(), 1e-12 * (1 + n)) << "n = " << n;
      EXPECT_NEAR(x.x(), y.x(), 1e-12 * (1 + n)) << "n = " << n;
      EXPECT_NEAR(x.y(), y.y(), 1e-12 * (1 + n)) << "n = " << n;
      EXPECT_NEAR(x.z(), y.z(), 1e-12 * (1 + n)) << "n = " << n;
    }
  }
}

}  // namespace
}  // namespace frametree
