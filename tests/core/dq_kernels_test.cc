// The kernels of dq_kernels.h: the vector form of the product gives the scalar form's bits,
// and each kernel matches an independent formula.
#include "frametree/core/dq_kernels.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

#include "frametree/core/dual_quaternion.h"
#include "frametree/core/quaternion.h"
#include "frametree/core/rigid_transform.h"
#include "test_util.h"

namespace frametree {
namespace {

using testing::kEps;
using testing::QuaternionNear;
using testing::Str;
using testing::TransformNear;
using testing::VectorNear;

// Dual quaternions with components over many magnitudes and both signs (and exact zeros), so
// that any difference in the order of the operations shows in the last bits.
DualQuaternion RandomDq(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_int_distribution<int> e(-30, 30);
  std::uniform_int_distribution<int> zero(0, 15);
  const auto c = [&] { return zero(rng) == 0 ? 0.0 : std::ldexp(u(rng), e(rng)); };
  return DualQuaternion(Quaternion(c(), c(), c(), c()), Quaternion(c(), c(), c(), c()));
}

RigidTransform RandomTransform(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  return RigidTransform::FromRotationTranslation(
      Quaternion(n(rng), n(rng), n(rng), n(rng)).Normalized(),
      Vector3(3 * n(rng), 3 * n(rng), 3 * n(rng)));
}

bool SameBits(const DualQuaternion& a, const DualQuaternion& b) {
  static_assert(sizeof(DualQuaternion) == 8 * sizeof(double));
  return std::memcmp(&a, &b, sizeof(DualQuaternion)) == 0;
}

DualQuaternion VectorProductDefault(const DualQuaternion& p, const DualQuaternion& q) {
  namespace vec = kernels::vec;
  return vec::Store<DualQuaternion>(vec::DualProduct(vec::Load(p), vec::Load(q)));
}

#if defined(__x86_64__)
// The same, compiled for AVX2 (as the frame tree's path product is).
__attribute__((target("avx2"))) DualQuaternion VectorProductAvx2(const DualQuaternion& p,
                                                                 const DualQuaternion& q) {
  namespace vec = kernels::vec;
  return vec::Store<DualQuaternion>(vec::DualProduct(vec::Load(p), vec::Load(q)));
}
#endif

TEST(DqKernels, VectorProductGivesTheScalarBits) {
  std::mt19937_64 rng(11);
#if defined(__x86_64__)
  __builtin_cpu_init();
  const bool avx2 = __builtin_cpu_supports("avx2") != 0;
#endif
  for (int i = 0; i < 20000; ++i) {
    const DualQuaternion p = RandomDq(rng), q = RandomDq(rng);
    const DualQuaternion scalar = kernels::DualProduct(p, q);
    ASSERT_TRUE(SameBits(scalar, VectorProductDefault(p, q)))
        << Str(scalar) << " vs " << Str(VectorProductDefault(p, q));
#if defined(__x86_64__)
    if (avx2) {
      ASSERT_TRUE(SameBits(scalar, VectorProductAvx2(p, q)))
          << Str(scalar) << " vs " << Str(VectorProductAvx2(p, q));
    }
#endif
    // Every product of the library is this one.
    ASSERT_TRUE(SameBits(scalar, p * q));
    ASSERT_TRUE(SameBits(scalar, p.ScalarProduct(q)));
  }
}

TEST(DqKernels, HamiltonProductIsTheTextbookOne) {
  const Quaternion i(0, 1, 0, 0), j(0, 0, 1, 0), k(0, 0, 0, 1), one(1, 0, 0, 0);
  EXPECT_TRUE(QuaternionNear(kernels::HamiltonProduct(i, j), k, 0));
  EXPECT_TRUE(QuaternionNear(kernels::HamiltonProduct(j, k), i, 0));
  EXPECT_TRUE(QuaternionNear(kernels::HamiltonProduct(k, i), j, 0));
  EXPECT_TRUE(QuaternionNear(kernels::HamiltonProduct(j, i), -k, 0));
  EXPECT_TRUE(QuaternionNear(kernels::HamiltonProduct(i, i), -one, 0));
  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int n = 0; n < 1000; ++n) {
    const Quaternion a(u(rng), u(rng), u(rng), u(rng)), b(u(rng), u(rng), u(rng), u(rng));
    // (a_w b_w − a·b, a_w b + b_w a + a × b).
    const Vector3 av = a.vec(), bv = b.vec();
    const Quaternion expected(a.w() * b.w() - av.Dot(bv), bv * a.w() + av * b.w() + av.Cross(bv));
    EXPECT_TRUE(QuaternionNear(kernels::HamiltonProduct(a, b), expected, 8 * kEps));
  }
}

TEST(DqKernels, TranslationIsTheImageOfTheOrigin) {
  std::mt19937_64 rng(13);
  for (int n = 0; n < 1000; ++n) {
    const RigidTransform X = RandomTransform(rng);
    EXPECT_TRUE(
        VectorNear(kernels::Translation(X.dual_quaternion()), X * Vector3(0, 0, 0), 64 * kEps));
  }
}

// ScLERP against its definition through the screw log and exp, X_a (X_a⁻¹ X_b)^τ.
TEST(DqKernels, ScLerpIsThePowerOfTheRelativeScrew) {
  std::mt19937_64 rng(14);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int n = 0; n < 1000; ++n) {
    const RigidTransform a = RandomTransform(rng), b = RandomTransform(rng);
    const double tau = u(rng);
    const RigidTransform expected = a * (a.Inverse() * b).Power(tau);
    const RigidTransform got = RigidTransform::FromRotationTranslation(
        kernels::ScLerp(a.dual_quaternion(), b.dual_quaternion(), tau).real(),
        kernels::Translation(kernels::ScLerp(a.dual_quaternion(), b.dual_quaternion(), tau)));
    EXPECT_TRUE(TransformNear(got, expected, 1e-12, 1e-11)) << "tau " << tau;
  }
}

// slerp+lerp against Eigen's slerp of the rotations and a lerp of the translations.
TEST(DqKernels, SlerpLerpIsSlerpOfRotationsAndLerpOfTranslations) {
  std::mt19937_64 rng(15);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int n = 0; n < 1000; ++n) {
    const RigidTransform a = RandomTransform(rng), b = RandomTransform(rng);
    const double tau = u(rng);
    const Quaternion qa = a.rotation(), qb = b.rotation();
    const Eigen::Quaterniond e =
        Eigen::Quaterniond(qa.w(), qa.x(), qa.y(), qa.z())
            .slerp(tau, Eigen::Quaterniond(qb.w(), qb.x(), qb.y(), qb.z()));
    const RigidTransform expected = RigidTransform::FromUnitRotationTranslation(
        Quaternion(e.w(), e.x(), e.y(), e.z()),
        a.translation() * (1 - tau) + b.translation() * tau);
    const DualQuaternion got = kernels::SlerpLerp(a.dual_quaternion(), b.dual_quaternion(), tau);
    EXPECT_TRUE(TransformNear(
        RigidTransform::FromRotationTranslation(got.real(), kernels::Translation(got)), expected,
        1e-12, 1e-11))
        << "tau " << tau;
  }
}

}  // namespace
}  // namespace frametree
