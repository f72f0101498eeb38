#include "frametree/core/rigid_transform.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <random>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "test_util.h"

namespace frametree {
namespace {

using testing::DualQuaternionNear;
using testing::EigenIsometry;
using testing::kEps;
using testing::MatchesEigen;
using testing::QuaternionNear;
using testing::RandomUnitQuaternion;
using testing::RandomVector;
using testing::TransformNear;
using testing::VectorNear;

constexpr double kPi = 3.14159265358979323846;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

DualQuaternion PointDq(const Vector3& v) {
  return DualQuaternion(Quaternion::Identity(), Quaternion::Pure(v));
}

// ---- The seed's equations 11–22 ----

// Eqs. 11–14: with Q = r + ε½tr, the combined conjugate gives Q V Q_ε† = 1 + ε(r v r† + t).
TEST(RigidTransformSeed, RotationThenTranslationActsThroughCombinedConjugate) {
  std::mt19937_64 rng(31);
  for (int n = 0; n < 50; ++n) {
    const Quaternion r = RandomUnitQuaternion(rng);
    const Vector3 t = RandomVector(rng, 10), v = RandomVector(rng, 10);
    const DualQuaternion Q = RigidTransform::FromRotationTranslation(r, t).dual_quaternion();
    EXPECT_TRUE(QuaternionNear(Q.dual(), Quaternion::Pure(t) * r * 0.5, 16 * kEps));
    // Eq. 11: Q_ε† = r† − ε½ r† t†.
    EXPECT_TRUE(DualQuaternionNear(
        Q.CombinedConjugate(),
        DualQuaternion(r.Conjugate(), -(r.Conjugate() * Quaternion::Pure(t).Conjugate()) * 0.5),
        16 * kEps));
    const DualQuaternion moved = Q * PointDq(v) * Q.CombinedConjugate();
    // |t|, |v| ≤ 17: tolerances are a few ulps of 17² (products of products).
    EXPECT_TRUE(DualQuaternionNear(moved, PointDq(r.Rotate(v) + t), 2e-13));
  }
}

// Erratum over eq. 12: with the quaternion conjugate Q† the translation cancels.
TEST(RigidTransformSeed, SandwichWithQuaternionConjugateLosesTranslation) {
  const Quaternion r = Quaternion::FromAxisAngle(Vector3(0, 0, 1), 0.8);
  const Vector3 t(1, 2, 3), v(0.5, -1, 2);
  const DualQuaternion Q = RigidTransform::FromRotationTranslation(r, t).dual_quaternion();
  const DualQuaternion wrong = Q * PointDq(v) * Q.QuaternionConjugate();
  EXPECT_TRUE(DualQuaternionNear(wrong, PointDq(r.Rotate(v)), 1e-14));  // t is gone
  EXPECT_FALSE(DualQuaternionNear(wrong, PointDq(r.Rotate(v) + t), 0.1));
}

// Eqs. 15–18: Q = r + ε½ r t gives 1 + ε r(v + t)r†: translation first, then rotation.
TEST(RigidTransformSeed, TranslationThenRotation) {
  std::mt19937_64 rng(32);
  for (int n = 0; n < 50; ++n) {
    const Quaternion r = RandomUnitQuaternion(rng);
    const Vector3 t = RandomVector(rng, 10), v = RandomVector(rng, 10);
    const RigidTransform X = RigidTransform::FromTranslationThenRotation(t, r);
    const DualQuaternion& Q = X.dual_quaternion();
    EXPECT_TRUE(QuaternionNear(Q.dual(), r * Quaternion::Pure(t) * 0.5, 16 * kEps));
    const DualQuaternion moved = Q * PointDq(v) * Q.CombinedConjugate();
    EXPECT_TRUE(DualQuaternionNear(moved, PointDq(r.Rotate(v + t)), 2e-13));
    EXPECT_TRUE(VectorNear(X * v, r.Rotate(v + t), 1e-13));
    // It is the stored convention with translation R t.
    EXPECT_TRUE(
        TransformNear(X, RigidTransform::FromRotationTranslation(r, r.Rotate(t)), 4 * kEps, 1e-13));
  }
}

// Eqs. 19–20: t = 2 r† d holds for Q = r + ε½ r t only; the stored form needs t = 2 d r†.
TEST(RigidTransformSeed, TranslationRecoveryDependsOnConvention) {
  const Quaternion r = Quaternion::FromAxisAngle(Vector3(1, 1, 0).Normalized(), 1.2);
  const Vector3 t(1, -2, 0.5);
  const DualQuaternion Qtr = RigidTransform::FromTranslationThenRotation(t, r).dual_quaternion();
  EXPECT_TRUE(VectorNear((r.Conjugate() * Qtr.dual() * 2.0).vec(), t, 1e-14));
  const DualQuaternion Qrt = RigidTransform::FromRotationTranslation(r, t).dual_quaternion();
  EXPECT_TRUE(VectorNear((Qrt.dual() * r.Conjugate() * 2.0).vec(), t, 1e-14));
  EXPECT_TRUE(VectorNear(RigidTransform::FromRotationTranslation(r, t).translation(), t, 1e-14));
  // Eq. 20 applied to the stored form gives the wrong vector (R⁻¹ t).
  EXPECT_FALSE(VectorNear((r.Conjugate() * Qrt.dual() * 2.0).vec(), t, 0.1));
}

// Eqs. 21–22: Q₂Q₁ V (Q₂Q₁)_ε† applies Q₁ first, then Q₂: the combined transform is Q₂Q₁.
// The seed's text ("Q₁Q₂") is a typo.
TEST(RigidTransformSeed, CompositionOrderIsQ2Q1) {
  const RigidTransform X1 = RigidTransform::FromRotationTranslation(
      Quaternion::FromAxisAngle(Vector3::UnitZ(), kPi / 2), Vector3(1, 0, 0));
  const RigidTransform X2 = RigidTransform::FromRotationTranslation(
      Quaternion::FromAxisAngle(Vector3::UnitX(), kPi / 2), Vector3(0, 0, 2));
  const Vector3 v(1, 2, 3);
  const DualQuaternion Q1 = X1.dual_quaternion(), Q2 = X2.dual_quaternion();
  const DualQuaternion Q21 = Q2 * Q1;
  // Eq. 21's left side: apply Q₁ then Q₂ (the combined conjugate reverses the product).
  const DualQuaternion stepwise =
      Q2 * (Q1 * PointDq(v) * Q1.CombinedConjugate()) * Q2.CombinedConjugate();
  EXPECT_TRUE(DualQuaternionNear(Q21 * PointDq(v) * Q21.CombinedConjugate(), stepwise, 1e-14));
  EXPECT_TRUE(VectorNear((X2 * X1) * v, X2 * (X1 * v), 1e-14));
  // By hand: X1 v = (−2, 1, 3) + (1, 0, 0) = (−1, 1, 3); X2 of that = (−1, −3, 1) + (0, 0, 2).
  EXPECT_TRUE(VectorNear((X2 * X1) * v, Vector3(-1, -3, 3), 1e-14));
  const DualQuaternion Q12 = Q1 * Q2;
  EXPECT_FALSE(DualQuaternionNear(Q12 * PointDq(v) * Q12.CombinedConjugate(), stepwise, 0.1));
}

// ---- Factories ----

TEST(RigidTransform, IdentityIsNeutral) {
  const RigidTransform I = RigidTransform::Identity();
  EXPECT_TRUE(VectorNear(I * Vector3(1, 2, 3), Vector3(1, 2, 3), 0));
  EXPECT_TRUE(VectorNear(I.translation(), Vector3(), 0));
  EXPECT_TRUE(QuaternionNear(I.rotation(), Quaternion::Identity(), 0));
}

TEST(RigidTransform, FromRotationTranslationRoundTripsAndMatchesEigen) {
  std::mt19937_64 rng(33);
  for (int n = 0; n < 100; ++n) {
    const Quaternion q = RandomUnitQuaternion(rng) * 1.5;  // normalised on ingest
    const Vector3 t = RandomVector(rng, 100);
    const RigidTransform X = RigidTransform::FromRotationTranslation(q, t);
    EXPECT_NEAR(X.rotation().Norm(), 1.0, 2 * kEps);
    EXPECT_NEAR(X.rotation().Dot(X.dual_quaternion().dual()), 0.0, 64 * kEps);  // ulps of |t|
    EXPECT_TRUE(VectorNear(X.translation(), t, 1e-13));                         // a few ulps of 170
    EXPECT_TRUE(MatchesEigen(X, EigenIsometry(q, t), 4 * kEps, 1e-13));
  }
}

TEST(RigidTransform, CheckedFactoryRejectsBadRotations) {
  const Vector3 t(1, 2, 3);
  EXPECT_FALSE(RigidTransform::FromRotationTranslationChecked(Quaternion(0, 0, 0, 0), t).ok());
  EXPECT_FALSE(RigidTransform::FromRotationTranslationChecked(Quaternion(2, 0, 0, 0), t).ok());
  EXPECT_FALSE(RigidTransform::FromRotationTranslationChecked(Quaternion(kNaN, 0, 0, 0), t).ok());
  EXPECT_FALSE(
      RigidTransform::FromRotationTranslationChecked(Quaternion(1, 0, 0, 0), {kInf, 0, 0}).ok());
  EXPECT_FALSE(RigidTransform::FromRotationTranslationChecked(
                   Quaternion(1 + 2 * RigidTransform::kUnitNormTolerance, 0, 0, 0), t)
                   .ok());
  absl::StatusOr<RigidTransform> ok =
      RigidTransform::FromRotationTranslationChecked(Quaternion(1 + 1e-6, 0, 0, 0), t);
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_NEAR(ok->rotation().Norm(), 1.0, 2 * kEps);
}

TEST(RigidTransform, FromDualQuaternionValidatesAndRenormalises) {
  const Quaternion r = Quaternion(1, -2, 0.5, 3).Normalized();
  const Quaternion d = Quaternion::Pure(Vector3(4, 5, 6)) * r * 0.5;
  absl::StatusOr<RigidTransform> X = RigidTransform::FromDualQuaternion(DualQuaternion(r, d));
  ASSERT_TRUE(X.ok()) << X.status();
  EXPECT_TRUE(VectorNear(X->translation(), Vector3(4, 5, 6), 1e-14));
  // Slightly off (within the documented tolerances): re-normalised exactly.
  absl::StatusOr<RigidTransform> Y =
      RigidTransform::FromDualQuaternion(DualQuaternion(r * (1 + 1e-7), d + r * 1e-8));
  ASSERT_TRUE(Y.ok()) << Y.status();
  EXPECT_NEAR(Y->rotation().Norm(), 1.0, 2 * kEps);
  EXPECT_NEAR(Y->rotation().Dot(Y->dual_quaternion().dual()), 0.0, 16 * kEps);
  // The translation is unchanged to first order by removing the r component of d.
  // d is scaled by 1/|r| with r: t = 2 d r† shrinks by 1/(1 + 1e-7); 1e-14: ulps of 6.
  EXPECT_TRUE(VectorNear(Y->translation(), Vector3(4, 5, 6) / (1 + 1e-7), 1e-14));

  EXPECT_FALSE(RigidTransform::FromDualQuaternion(DualQuaternion(Quaternion(0, 0, 0, 0), d)).ok());
  EXPECT_FALSE(RigidTransform::FromDualQuaternion(DualQuaternion(r * 1.01, d)).ok());
  EXPECT_FALSE(RigidTransform::FromDualQuaternion(DualQuaternion(r, d + r * 0.01)).ok());
  EXPECT_FALSE(
      RigidTransform::FromDualQuaternion(DualQuaternion(r, Quaternion(kNaN, 0, 0, 0))).ok());
  EXPECT_FALSE(
      RigidTransform::FromDualQuaternion(DualQuaternion(Quaternion(kInf, 0, 0, 0), d)).ok());
}

// 1e6 m translations: r·d of a valid pose carries ~1e-10 of absolute round-off, which an
// absolute tolerance would reject.
TEST(RigidTransform, FromDualQuaternionAcceptsLargeTranslations) {
  std::mt19937_64 rng(34);
  for (int n = 0; n < 100; ++n) {
    const Quaternion r = RandomUnitQuaternion(rng);
    const Vector3 t = RandomVector(rng, 1e6);
    const Quaternion d = Quaternion::Pure(t) * r * 0.5;
    absl::StatusOr<RigidTransform> X = RigidTransform::FromDualQuaternion(DualQuaternion(r, d));
    ASSERT_TRUE(X.ok()) << X.status();
    EXPECT_TRUE(VectorNear(X->translation(), t, 1e-9));  // a few ulps of 1.7e6
  }
}

TEST(RigidTransform, MatrixRoundTripAndValidation) {
  std::mt19937_64 rng(35);
  for (int n = 0; n < 50; ++n) {
    const Quaternion q = RandomUnitQuaternion(rng);
    const Vector3 t = RandomVector(rng, 10);
    const RigidTransform X = RigidTransform::FromRotationTranslation(q, t);
    const Matrix4 m = X.ToMatrix4();
    const Eigen::Matrix4d e = EigenIsometry(q, t).matrix();
    for (int i = 0; i < 4; ++i) {
      for (int j = 0; j < 4; ++j) EXPECT_NEAR(m[i][j], e(i, j), 1e-14);  // ulps of |t| ≤ 17
    }
    absl::StatusOr<RigidTransform> back = RigidTransform::FromMatrix4(m);
    ASSERT_TRUE(back.ok());
    EXPECT_TRUE(TransformNear(*back, X, 8 * kEps, 1e-14));
    absl::StatusOr<RigidTransform> back34 = RigidTransform::FromMatrix34(X.ToMatrix34());
    ASSERT_TRUE(back34.ok());
    EXPECT_TRUE(TransformNear(*back34, X, 8 * kEps, 1e-14));
  }
  Matrix4 m = RigidTransform::Identity().ToMatrix4();
  m[0][0] = 1.01;  // not orthonormal
  EXPECT_FALSE(RigidTransform::FromMatrix4(m).ok());
  m = RigidTransform::Identity().ToMatrix4();
  m[2][2] = -1;  // a reflection
  EXPECT_FALSE(RigidTransform::FromMatrix4(m).ok());
  m = RigidTransform::Identity().ToMatrix4();
  m[3][0] = 0.5;  // not affine
  EXPECT_FALSE(RigidTransform::FromMatrix4(m).ok());
  m = RigidTransform::Identity().ToMatrix4();
  m[1][3] = kNaN;
  EXPECT_FALSE(RigidTransform::FromMatrix4(m).ok());
}

// ---- Operations against Eigen ----

TEST(RigidTransform, ComposeInverseApplyMatchEigen) {
  std::mt19937_64 rng(36);
  for (int n = 0; n < 200; ++n) {
    const Quaternion qa = RandomUnitQuaternion(rng), qb = RandomUnitQuaternion(rng);
    const Vector3 ta = RandomVector(rng, 10), tb = RandomVector(rng, 10);
    const Vector3 p = RandomVector(rng, 10);
    const RigidTransform X_AB = RigidTransform::FromRotationTranslation(qa, ta);
    const RigidTransform X_BC = RigidTransform::FromRotationTranslation(qb, tb);
    const Eigen::Isometry3d E_AB = EigenIsometry(qa, ta), E_BC = EigenIsometry(qb, tb);
    // Tolerances: a few ulps of the O(30) coordinates involved (Eigen's side goes through a
    // rotation matrix and back: 5 ulps of angle apart when clang compiles it).
    EXPECT_TRUE(MatchesEigen(X_AB * X_BC, E_AB * E_BC, 8 * kEps, 1e-13));
    EXPECT_TRUE(MatchesEigen(X_AB.Inverse(), E_AB.inverse(), 8 * kEps, 1e-13));
    EXPECT_TRUE(VectorNear(X_AB * p, testing::FromEigen(E_AB * testing::ToEigen(p)), 1e-13));
    EXPECT_TRUE(VectorNear(X_AB.TransformPoint(p), X_AB * p, 0));
    EXPECT_TRUE(VectorNear(X_AB.RotateVector(p),
                           testing::FromEigen(E_AB.linear() * testing::ToEigen(p)), 1e-13));
    RigidTransform X = X_AB;
    X *= X_BC;
    EXPECT_TRUE(testing::SameDualQuaternion(X, X_AB * X_BC));
  }
}

TEST(RigidTransform, TransformPointsMatchesOnePointApply) {
  const RigidTransform X = RigidTransform::FromRotationTranslation(Quaternion(0.2, -0.4, 0.1, 0.9),
                                                                   Vector3(1e3, -2, 0.5));
  std::mt19937_64 rng(37);
  std::vector<Vector3> in(1000), out(1000);
  for (Vector3& p : in) p = RandomVector(rng, 100);
  ASSERT_TRUE(X.TransformPoints(in, absl::MakeSpan(out)).ok());
  for (size_t i = 0; i < in.size(); ++i) {
    EXPECT_TRUE(VectorNear(out[i], X * in[i], 1e-12));  // ulps of 1.2e3
  }
  // In place.
  std::vector<Vector3> same = in;
  ASSERT_TRUE(X.TransformPoints(same, absl::MakeSpan(same)).ok());
  EXPECT_TRUE(VectorNear(same[17], out[17], 0));
  std::vector<Vector3> short_out(3);
  EXPECT_FALSE(X.TransformPoints(in, absl::MakeSpan(short_out)).ok());
}

// A 1e-9 rad rotation applied 1e6 m away moves a point by 1 mm: it must not be lost.
TEST(RigidTransform, LargeLeverArmKeepsTinyRotation) {
  const RigidTransform X = RigidTransform::FromRotationTranslation(
      Quaternion::FromAxisAngle(Vector3::UnitZ(), 1e-9), Vector3(0, 0, 0));
  const Vector3 p(1e6, 0, 0);
  // Expected: (1e6 cos 1e-9, 1e6 sin 1e-9, 0); 1e-9 m = a few ulps of 1e6.
  EXPECT_TRUE(VectorNear(X * p, Vector3(1e6 * std::cos(1e-9), 1e6 * std::sin(1e-9), 0), 1e-9));
  EXPECT_NEAR((X * p).y, 1e-3, 1e-12);
}

TEST(RigidTransform, LargeTranslationsComposeAccurately) {
  std::mt19937_64 rng(38);
  for (int n = 0; n < 50; ++n) {
    const Quaternion qa = RandomUnitQuaternion(rng), qb = RandomUnitQuaternion(rng);
    const Vector3 ta = RandomVector(rng, 1e6), tb = RandomVector(rng, 1e6);
    const RigidTransform X = RigidTransform::FromRotationTranslation(qa, ta) *
                             RigidTransform::FromRotationTranslation(qb, tb);
    // Relative accuracy ~1e-15 of 3.5e6 m.
    EXPECT_TRUE(MatchesEigen(X, EigenIsometry(qa, ta) * EigenIsometry(qb, tb), 8 * kEps, 1e-8));
    EXPECT_TRUE(TransformNear(X * X.Inverse(), RigidTransform::Identity(), 8 * kEps, 1e-8));
  }
}

// ---- Screw, log/exp, power ----

TEST(RigidTransform, ScrewParametersOfAKnownScrew) {
  // 90° about the z-parallel line through (1, 0, 0), advancing 2 m along it.
  const Vector3 p(1, 0, 0);
  const Quaternion r = Quaternion::FromAxisAngle(Vector3::UnitZ(), kPi / 2);
  // t = (I − R) p + d l = (1, 0, 0) − (0, 1, 0) + (0, 0, 2).
  const RigidTransform X = RigidTransform::FromRotationTranslation(r, Vector3(1, -1, 2));
  const ScrewParameters s = X.ToScrew();
  EXPECT_TRUE(VectorNear(s.axis, Vector3::UnitZ(), 4 * kEps));
  EXPECT_NEAR(s.angle, kPi / 2, 4 * kEps);
  EXPECT_NEAR(s.distance, 2, 4 * kEps);
  EXPECT_NEAR(s.pitch, 2 / (kPi / 2), 4 * kEps);
  EXPECT_TRUE(VectorNear(s.moment, p.Cross(Vector3::UnitZ()), 8 * kEps));  // (0, −1, 0)
  absl::StatusOr<RigidTransform> back = RigidTransform::FromScrew(s);
  ASSERT_TRUE(back.ok());
  EXPECT_TRUE(TransformNear(*back, X, 8 * kEps, 8 * kEps));
}

TEST(RigidTransform, ScrewOfPureTranslationAndIdentity) {
  const ScrewParameters s = RigidTransform::FromTranslation(Vector3(0, 3, 4)).ToScrew();
  EXPECT_EQ(s.angle, 0);
  EXPECT_EQ(s.distance, 5);
  EXPECT_TRUE(std::isinf(s.pitch));
  EXPECT_TRUE(VectorNear(s.axis, Vector3(0, 0.6, 0.8), 2 * kEps));
  const ScrewParameters id = RigidTransform::Identity().ToScrew();
  EXPECT_EQ(id.angle, 0);
  EXPECT_EQ(id.distance, 0);
  EXPECT_FALSE(RigidTransform::FromScrew({Vector3(1, 1, 0), 1, 0, 0, Vector3()}).ok());
  EXPECT_FALSE(RigidTransform::FromScrew({Vector3::UnitX(), 1, 0, 0, Vector3(1, 0, 0)}).ok());
}

Eigen::Matrix4d Hat(const Twist& x) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Zero();
  m(0, 1) = -x.angular.z;
  m(0, 2) = x.angular.y;
  m(1, 0) = x.angular.z;
  m(1, 2) = -x.angular.x;
  m(2, 0) = -x.angular.y;
  m(2, 1) = x.angular.x;
  m(0, 3) = x.linear.x;
  m(1, 3) = x.linear.y;
  m(2, 3) = x.linear.z;
  return m;
}

Eigen::Isometry3d AsIsometry(const Eigen::Matrix4d& m) {
  Eigen::Isometry3d X;
  X.matrix() = m;
  return X;
}

// exp of a twist agrees with the matrix exponential of its 4x4 hat (Eigen's expm).
TEST(RigidTransform, ExpMatchesMatrixExponential) {
  std::mt19937_64 rng(39);
  std::vector<Twist> twists = {{Vector3(), Vector3(1, 2, 3)},
                               {Vector3(1e-9, 0, 0), Vector3(0, 1, 0)},
                               {Vector3(0, 0, 1e-3), Vector3(5, 0, 1)},
                               {Vector3(0, 0, kPi - 1e-3), Vector3(1, 1, 1)}};
  for (int n = 0; n < 50; ++n) twists.push_back({RandomVector(rng, 1.8), RandomVector(rng, 5)});
  for (const Twist& x : twists) {
    const Eigen::Matrix4d e = Hat(x).exp();
    // Eigen's Padé expm is accurate to ~1e-15 relative on these norms.
    EXPECT_TRUE(MatchesEigen(RigidTransform::Exp(x), AsIsometry(e), 1e-14, 1e-13))
        << testing::Str(x.angular);
  }
}

TEST(RigidTransform, LogInvertsExp) {
  std::mt19937_64 rng(40);
  for (int n = 0; n < 100; ++n) {
    const Twist x{RandomVector(rng, 1.7), RandomVector(rng, 5)};  // |ω| < π
    const Twist back = RigidTransform::Exp(x).Log();
    // Conditioning of log grows like 1/(π − θ); these samples stay ≥ 0.2 from π.
    EXPECT_TRUE(VectorNear(back.angular, x.angular, 1e-14));
    EXPECT_TRUE(VectorNear(back.linear, x.linear, 1e-13));
  }
}

TEST(RigidTransform, PowerIsRepeatedComposition) {
  const RigidTransform X =
      RigidTransform::FromRotationTranslation(Quaternion(0.9, 0.1, -0.3, 0.2), Vector3(1, -2, 0.5));
  EXPECT_TRUE(TransformNear(X.Power(2), X * X, 1e-15, 1e-14));
  EXPECT_TRUE(TransformNear(X.Power(3), X * X * X, 1e-15, 1e-14));
  EXPECT_TRUE(TransformNear(X.Power(0.5) * X.Power(0.5), X, 1e-15, 1e-14));
  EXPECT_TRUE(TransformNear(X.Power(-1), X.Inverse(), 1e-15, 1e-14));
  EXPECT_TRUE(testing::SameDualQuaternion(X.Power(0), RigidTransform::Identity()));
}

// ---- Interpolation ----

TEST(RigidTransform, ScLerpMatchesMatrixLogExp) {
  std::mt19937_64 rng(41);
  for (int n = 0; n < 50; ++n) {
    const Quaternion qa = RandomUnitQuaternion(rng), qb = RandomUnitQuaternion(rng);
    const Vector3 ta = RandomVector(rng, 5), tb = RandomVector(rng, 5);
    const RigidTransform a = RigidTransform::FromRotationTranslation(qa, ta);
    const RigidTransform b = RigidTransform::FromRotationTranslation(qb, tb);
    if (a.RotationAngleTo(b) > 3.0) continue;  // logm is ill-conditioned next to π
    const Eigen::Matrix4d Ma = EigenIsometry(qa, ta).matrix(), Mb = EigenIsometry(qb, tb).matrix();
    const Eigen::Matrix4d L = (Ma.inverse() * Mb).log();
    for (double tau : {0.25, 0.5, 0.75}) {
      const Eigen::Matrix4d S = Ma * (tau * L).exp();
      // Eigen's logm/expm: ~1e-13 on these sizes.
      EXPECT_TRUE(MatchesEigen(RigidTransform::ScLerp(a, b, tau), AsIsometry(S), 1e-12, 1e-12));
    }
  }
}

TEST(RigidTransform, ScLerpHandlesPureTranslationAndNearPi) {
  const RigidTransform a = RigidTransform::FromTranslation(Vector3(1, 2, 3));
  const RigidTransform b = RigidTransform::FromTranslation(Vector3(-3, 0, 7));
  EXPECT_TRUE(TransformNear(RigidTransform::ScLerp(a, b, 0.25),
                            RigidTransform::FromTranslation({0, 1.5, 4}), 0, 1e-15));
  // 179.9° about z, pure rotation about the origin: ScLERP = slerp, translation stays 0.
  const double big = kPi * 179.9 / 180;
  const RigidTransform c = RigidTransform::FromRotation(Quaternion::Identity());
  const RigidTransform d =
      RigidTransform::FromRotation(Quaternion::FromAxisAngle(Vector3::UnitZ(), big));
  const RigidTransform mid = RigidTransform::ScLerp(c, d, 0.5);
  EXPECT_NEAR(mid.rotation().ToAxisAngle().angle, big / 2, 1e-15);
  EXPECT_TRUE(VectorNear(mid.translation(), Vector3(), 1e-15));
}

TEST(RigidTransform, SlerpLerpIsSlerpPlusLerp) {
  const Quaternion qa = Quaternion(0.3, 0.1, 0.9, -0.2).Normalized();
  const Quaternion qb = Quaternion(-0.5, 0.4, 0.2, 0.7).Normalized();  // other hemisphere
  const RigidTransform a = RigidTransform::FromRotationTranslation(qa, Vector3(1, 0, 0));
  const RigidTransform b = RigidTransform::FromRotationTranslation(qb, Vector3(0, 4, 0));
  const RigidTransform s = RigidTransform::SlerpLerp(a, b, 0.25);
  EXPECT_TRUE(VectorNear(s.translation(), Vector3(0.75, 1, 0), 1e-15));
  EXPECT_LE(s.rotation().AngleTo(Quaternion::Slerp(qa, qb, 0.25)), 4 * kEps);
  // Same rotation as ScLERP, different translation (the curves differ when both change).
  const RigidTransform sc = RigidTransform::ScLerp(a, b, 0.25);
  EXPECT_LE(s.rotation().AngleTo(sc.rotation()), 1e-15);
  EXPECT_GT(s.TranslationDistanceTo(sc), 1e-3);
}

// ---- Normalisation, comparison, sign ----

// 1e6 compositions of a fixed screw step, renormalising as a long-running tree would: the
// unit invariant holds to round-off and the result matches the closed-form screw.
TEST(RigidTransform, MillionCompositionsStayUnitAndAccurate) {
  const Vector3 axis = Vector3(1, 2, 2) / 3.0;
  const Vector3 moment = Vector3(2, -1, 0).Cross(axis);
  const double step_angle = 1e-3, step_distance = 1e-4;
  const RigidTransform step =
      *RigidTransform::FromScrew({axis, step_angle, step_distance, 0, moment});
  RigidTransform X = RigidTransform::Identity();
  constexpr int kSteps = 1000000;
  for (int i = 0; i < kSteps; ++i) X = (X * step).Normalized();
  const DualQuaternion& Q = X.dual_quaternion();
  EXPECT_NEAR(Q.real().Norm(), 1.0, 4 * kEps);
  EXPECT_NEAR(Q.real().Dot(Q.dual()), 0.0, 16 * kEps * (1 + Q.dual().Norm()));
  const RigidTransform expected =
      *RigidTransform::FromScrew({axis, kSteps * step_angle, kSteps * step_distance, 0, moment});
  // Round-off accumulates ~linearly: 1e6 steps × a few ulps ≈ 1e-9.
  EXPECT_TRUE(TransformNear(X, expected, 1e-8, 1e-8));
}

TEST(RigidTransform, NormalizedRestoresInvariant) {
  absl::StatusOr<RigidTransform> X = RigidTransform::FromDualQuaternion(
      DualQuaternion(Quaternion(1 + 5e-6, 0, 0, 0), Quaternion(1e-7, 1, 2, 3)));
  ASSERT_TRUE(X.ok()) << X.status();
  EXPECT_NEAR(X->rotation().Norm(), 1, 2 * kEps);
  EXPECT_NEAR(X->rotation().Dot(X->dual_quaternion().dual()), 0, 4 * kEps);
}

TEST(RigidTransform, IsApproxIsSignInsensitiveWithSeparateTolerances) {
  const Quaternion q = Quaternion(0.1, 0.7, -0.3, 0.2).Normalized();
  const RigidTransform a = RigidTransform::FromRotationTranslation(q, Vector3(1, 2, 3));
  const RigidTransform minus = RigidTransform::FromRotationTranslation(-q, Vector3(1, 2, 3));
  EXPECT_TRUE(a.IsApprox(minus, 4 * kEps, 1e-15));
  const RigidTransform turned =
      a * RigidTransform::FromRotation(Quaternion::FromAxisAngle(Vector3::UnitX(), 1e-6));
  EXPECT_FALSE(a.IsApprox(turned, 1e-7, 1.0));
  EXPECT_TRUE(a.IsApprox(turned, 2e-6, 1e-14));
  const RigidTransform moved = RigidTransform::FromRotationTranslation(q, Vector3(1, 2, 3 + 1e-6));
  EXPECT_FALSE(a.IsApprox(moved, 1.0, 1e-7));
  EXPECT_TRUE(a.IsApprox(moved, 4 * kEps, 2e-6));  // AngleTo rounds r_a† r_b
  EXPECT_NEAR(a.RotationAngleTo(turned), 1e-6, 1e-15);
  EXPECT_NEAR(a.TranslationDistanceTo(moved), 1e-6, 1e-15);
}

TEST(RigidTransform, CanonicalizedHasNonNegativeW) {
  const RigidTransform X =
      RigidTransform::FromRotationTranslation(Quaternion(-0.5, 0.5, 0.5, 0.5), Vector3(1, 2, 3));
  const RigidTransform C = X.Canonicalized();
  EXPECT_GT(C.rotation().w(), 0);
  EXPECT_TRUE(DualQuaternionNear(C.dual_quaternion(), -X.dual_quaternion(), 0));
  EXPECT_TRUE(VectorNear(C.translation(), X.translation(), 0));
}

}  // namespace
}  // namespace frametree
