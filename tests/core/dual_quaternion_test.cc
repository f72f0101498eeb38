// The seed's dual-quaternion identities (eqs. 5–10) and its errata in this part.
#include "frametree/core/dual_quaternion.h"

#include <gtest/gtest.h>

#include <random>

#include "test_util.h"

namespace frametree {
namespace {

using testing::DualQuaternionNear;
using testing::kEps;
using testing::QuaternionNear;

// General (not unit) dual quaternions with O(1) components: products are exact to a few ulps
// of 1, so 16 eps absorbs the round-off of one or two products.
constexpr double kTol = 16 * kEps;

DualQuaternion RandomDq(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  return DualQuaternion(Quaternion(u(rng), u(rng), u(rng), u(rng)),
                        Quaternion(u(rng), u(rng), u(rng), u(rng)));
}

TEST(DualQuaternion, ProductMatchesDefinition) {
  std::mt19937_64 rng(7);
  for (int i = 0; i < 100; ++i) {
    const DualQuaternion a = RandomDq(rng), b = RandomDq(rng);
    const DualQuaternion ab = a * b;
    // Q₁Q₂ = r₁r₂ + ε(r₁d₂ + d₁r₂) (eq. 7 corrected, eq. 8's starting point).
    EXPECT_TRUE(QuaternionNear(ab.real(), a.real() * b.real(), kTol));
    EXPECT_TRUE(QuaternionNear(ab.dual(), a.real() * b.dual() + a.dual() * b.real(), kTol));
    // operator* and the product spelled out as quaternion products agree.
    EXPECT_TRUE(DualQuaternionNear(ab, a.ScalarProduct(b), kTol));
  }
}

TEST(DualQuaternion, SumAndScalarProduct) {
  const DualQuaternion a(Quaternion(1, 2, 3, 4), Quaternion(5, 6, 7, 8));
  const DualQuaternion b(Quaternion(-1, 0.5, 0, 2), Quaternion(0, 1, -1, 0.25));
  const DualQuaternion sum = a + b;
  EXPECT_TRUE(QuaternionNear(sum.real(), Quaternion(0, 2.5, 3, 6), 0));
  EXPECT_TRUE(QuaternionNear(sum.dual(), Quaternion(5, 7, 6, 8.25), 0));
  const DualQuaternion twice = a * 2.0;
  EXPECT_TRUE(QuaternionNear(twice.dual(), Quaternion(10, 12, 14, 16), 0));
  // (2 + 3ε)(r + εd) = 2r + ε(2d + 3r).
  const DualQuaternion dn = a * DualNumber(2, 3);
  EXPECT_TRUE(QuaternionNear(dn.real(), Quaternion(2, 4, 6, 8), 0));
  EXPECT_TRUE(QuaternionNear(dn.dual(), Quaternion(13, 18, 23, 28), 0));
}

// Seed eq. 5: the three conjugates, by name.
TEST(DualQuaternion, ThreeConjugates) {
  const Quaternion r(1, 2, 3, 4), d(5, 6, 7, 8);
  const DualQuaternion q(r, d);
  EXPECT_TRUE(
      DualQuaternionNear(q.QuaternionConjugate(), DualQuaternion(r.Conjugate(), d.Conjugate()), 0));
  EXPECT_TRUE(DualQuaternionNear(q.DualConjugate(), DualQuaternion(r, -d), 0));
  EXPECT_TRUE(
      DualQuaternionNear(q.CombinedConjugate(), DualQuaternion(r.Conjugate(), -d.Conjugate()), 0));
}

// Seed eq. 6: (pq)† = q†p† for quaternions.
TEST(DualQuaternion, QuaternionConjugateReversesQuaternionProducts) {
  std::mt19937_64 rng(8);
  for (int i = 0; i < 100; ++i) {
    const DualQuaternion a = RandomDq(rng), b = RandomDq(rng);
    EXPECT_TRUE(QuaternionNear((a.real() * b.real()).Conjugate(),
                               b.real().Conjugate() * a.real().Conjugate(), kTol));
  }
}

// Seed eq. 8: (Q₁Q₂)† = Q₂†Q₁†, and the same for the combined conjugate.
TEST(DualQuaternion, QuaternionAndCombinedConjugatesReverseProducts) {
  std::mt19937_64 rng(9);
  for (int i = 0; i < 100; ++i) {
    const DualQuaternion a = RandomDq(rng), b = RandomDq(rng);
    EXPECT_TRUE(DualQuaternionNear((a * b).QuaternionConjugate(),
                                   b.QuaternionConjugate() * a.QuaternionConjugate(), kTol));
    EXPECT_TRUE(DualQuaternionNear((a * b).CombinedConjugate(),
                                   b.CombinedConjugate() * a.CombinedConjugate(), kTol));
  }
}

// The dual conjugate does not reverse products: it distributes in order.
TEST(DualQuaternion, DualConjugateDoesNotReverseProducts) {
  std::mt19937_64 rng(10);
  for (int i = 0; i < 100; ++i) {
    const DualQuaternion a = RandomDq(rng), b = RandomDq(rng);
    EXPECT_TRUE(
        DualQuaternionNear((a * b).DualConjugate(), a.DualConjugate() * b.DualConjugate(), kTol));
    // Random quaternions do not commute: the reversed order is far off.
    EXPECT_FALSE(
        DualQuaternionNear((a * b).DualConjugate(), b.DualConjugate() * a.DualConjugate(), 1e-3));
  }
}

// Erratum in eq. 7: its first line multiplies (r₁† + εd₁)(r₂† + εd₂), which is not Q₁Q₂.
TEST(DualQuaternion, SeedEq7FirstLineIsATypo) {
  std::mt19937_64 rng(11);
  const DualQuaternion a = RandomDq(rng), b = RandomDq(rng);
  const DualQuaternion typo = DualQuaternion(a.real().Conjugate(), a.dual()) *
                              DualQuaternion(b.real().Conjugate(), b.dual());
  EXPECT_FALSE(DualQuaternionNear(typo, a * b, 1e-3));
  // The result eq. 7 reaches (eq. 8) holds for the true product (see the test above).
}

// Seed eqs. 9–10: V = 1 + εv; V† = 1 − εv = V_ε and V_ε† = V. The seed's V† = −V is wrong.
TEST(DualQuaternion, PointConjugatesAndSeedEq10Erratum) {
  const Vector3 v(0.5, -2, 3);
  const DualQuaternion V(Quaternion::Identity(), Quaternion::Pure(v));
  const DualQuaternion one_minus_eps_v(Quaternion::Identity(), Quaternion::Pure(-v));
  EXPECT_TRUE(DualQuaternionNear(V.QuaternionConjugate(), one_minus_eps_v, 0));
  EXPECT_TRUE(DualQuaternionNear(V.DualConjugate(), one_minus_eps_v, 0));
  EXPECT_TRUE(DualQuaternionNear(V.CombinedConjugate(), V, 0));
  // Erratum: V† is not −V (nor is v† = −v the same thing as V†).
  EXPECT_FALSE(DualQuaternionNear(V.QuaternionConjugate(), -V, 0.5));
}

TEST(DualQuaternion, NormIsADualNumber) {
  std::mt19937_64 rng(12);
  for (int i = 0; i < 50; ++i) {
    const DualQuaternion q = RandomDq(rng);
    // Q Q† = |r|² + ε 2 r·d: its vector parts vanish.
    const DualQuaternion qq = q * q.QuaternionConjugate();
    EXPECT_TRUE(QuaternionNear(qq.real(), Quaternion(q.real().SquaredNorm(), 0, 0, 0), kTol));
    EXPECT_TRUE(QuaternionNear(qq.dual(), Quaternion(2 * q.real().Dot(q.dual()), 0, 0, 0), kTol));
    absl::StatusOr<DualNumber> n = q.Norm();
    ASSERT_TRUE(n.ok());
    // ‖Q‖² = Q Q†.
    const DualNumber n2 = *n * *n;
    EXPECT_NEAR(n2.real(), q.SquaredNorm().real(), kTol);
    EXPECT_NEAR(n2.dual(), q.SquaredNorm().dual(), kTol);
  }
}

TEST(DualQuaternion, UnitNormIsOne) {
  const Quaternion r = Quaternion(1, 2, 3, 4).Normalized();
  const Quaternion d = Quaternion::Pure(Vector3(4, 5, 6)) * r * 0.5;  // ½ t r: r·d = 0
  absl::StatusOr<DualNumber> n = DualQuaternion(r, d).Norm();
  ASSERT_TRUE(n.ok());
  EXPECT_NEAR(n->real(), 1.0, 2 * kEps);   // one rounding in the normalisation
  EXPECT_NEAR(n->dual(), 0.0, 16 * kEps);  // r·d of O(5) values: a few ulps of 5
}

TEST(DualQuaternion, InverseOfGeneralDualQuaternion) {
  std::mt19937_64 rng(13);
  for (int i = 0; i < 100; ++i) {
    const DualQuaternion q = RandomDq(rng);
    absl::StatusOr<DualQuaternion> inv = q.Inverse();
    ASSERT_TRUE(inv.ok());
    // Conditioning ~ 1/|r|²: tolerance relative to it.
    const double tol = 64 * kEps / q.real().SquaredNorm();
    EXPECT_TRUE(DualQuaternionNear(q * *inv, DualQuaternion::Identity(), tol));
    EXPECT_TRUE(DualQuaternionNear(*inv * q, DualQuaternion::Identity(), tol));
  }
  EXPECT_FALSE(DualQuaternion(Quaternion(0, 0, 0, 0), Quaternion(1, 0, 0, 0)).Inverse().ok());
}

}  // namespace
}  // namespace frametree
