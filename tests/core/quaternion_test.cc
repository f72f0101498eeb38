#include "frametree/core/quaternion.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "test_util.h"

namespace frametree {
namespace {

using testing::kEps;
using testing::QuaternionNear;
using testing::RandomUnitQuaternion;
using testing::RandomVector;
using testing::VectorNear;

constexpr double kPi = 3.14159265358979323846;

TEST(Quaternion, HamiltonUnits) {
  const Quaternion i(0, 1, 0, 0), j(0, 0, 1, 0), k(0, 0, 0, 1), m1(-1, 0, 0, 0);
  EXPECT_TRUE(QuaternionNear(i * i, m1, 0));
  EXPECT_TRUE(QuaternionNear(j * j, m1, 0));
  EXPECT_TRUE(QuaternionNear(k * k, m1, 0));
  EXPECT_TRUE(QuaternionNear(i * j * k, m1, 0));
  EXPECT_TRUE(QuaternionNear(i * j, k, 0));  // Hamilton, not JPL
  EXPECT_TRUE(QuaternionNear(j * i, -k, 0));
}

TEST(Quaternion, ProductMatchesEigen) {
  std::mt19937_64 rng(21);
  for (int n = 0; n < 100; ++n) {
    const Quaternion a = RandomUnitQuaternion(rng), b = RandomUnitQuaternion(rng);
    const Eigen::Quaterniond e = Eigen::Quaterniond(a.w(), a.x(), a.y(), a.z()) *
                                 Eigen::Quaterniond(b.w(), b.x(), b.y(), b.z());
    // Unit inputs: each component is a 4-term sum of O(1) products.
    EXPECT_TRUE(QuaternionNear(a * b, Quaternion(e.w(), e.x(), e.y(), e.z()), 4 * kEps));
  }
}

// Seed eq. 13/17: for a pure quaternion (a vector) t† = −t.
TEST(Quaternion, PureQuaternionConjugateIsNegation) {
  const Quaternion t = Quaternion::Pure(Vector3(1, -2, 3));
  EXPECT_TRUE(QuaternionNear(t.Conjugate(), -t, 0));
}

TEST(Quaternion, RotateMatchesSandwichAndEigen) {
  std::mt19937_64 rng(22);
  for (int n = 0; n < 100; ++n) {
    const Quaternion r = RandomUnitQuaternion(rng);
    const Vector3 v = RandomVector(rng, 10);
    const Vector3 sandwich = (r * Quaternion::Pure(v) * r.Conjugate()).vec();
    const Eigen::Vector3d e = Eigen::Quaterniond(r.w(), r.x(), r.y(), r.z()) * testing::ToEigen(v);
    // |v| ≤ 17: a few ulps of 17.
    EXPECT_TRUE(VectorNear(r.Rotate(v), sandwich, 64 * kEps));
    EXPECT_TRUE(VectorNear(r.Rotate(v), testing::FromEigen(e), 64 * kEps));
  }
  // 90° about z maps x to y (exact up to the rounding of cos/sin 45°).
  EXPECT_TRUE(
      VectorNear(Quaternion::FromAxisAngle(Vector3::UnitZ(), kPi / 2).Rotate(Vector3::UnitX()),
                 Vector3::UnitY(), 4 * kEps));
}

TEST(Quaternion, NormalizationAndNorm) {
  const Quaternion q(1, 2, 3, 4);
  EXPECT_DOUBLE_EQ(q.Norm(), std::sqrt(30.0));
  EXPECT_NEAR(q.Normalized().Norm(), 1.0, 2 * kEps);  // one rounding each way
  EXPECT_DOUBLE_EQ(q.Dot(Quaternion(1, 1, 1, 1)), 10.0);
}

TEST(Quaternion, AxisAngleRoundTrip) {
  const Vector3 axis = Vector3(-1, 2, 0.5).Normalized();
  for (double angle : {0.0, 1e-12, 1e-9, 1e-3, 0.5, 2.0, kPi - 1e-9, kPi}) {
    const AxisAngle aa = Quaternion::FromAxisAngle(axis, angle).ToAxisAngle();
    // atan2-based: the angle is exact to a few ulps even at 1e-12 (acos would lose it all).
    EXPECT_NEAR(aa.angle, angle, 8 * kEps * angle) << angle;
    if (angle > 0) {
      EXPECT_TRUE(VectorNear(aa.axis, axis, 8 * kEps)) << angle;
    }
  }
  // A negative angle is the same rotation with the opposite axis.
  const AxisAngle neg = Quaternion::FromAxisAngle(axis, -0.5).ToAxisAngle();
  EXPECT_NEAR(neg.angle, 0.5, 4 * kEps);
  EXPECT_TRUE(VectorNear(neg.axis, -axis, 8 * kEps));
}

TEST(Quaternion, RotationMatrixMatchesEigenAndRoundTrips) {
  std::mt19937_64 rng(23);
  std::vector<Quaternion> qs = {Quaternion(0, 1, 0, 0), Quaternion(0, 0, 1, 0),
                                Quaternion(0, 0, 0, 1),
                                Quaternion(0, Vector3(1, 1, 1).Normalized()),
                                Quaternion::FromAxisAngle(Vector3::UnitY(), kPi - 1e-7)};
  for (int n = 0; n < 100; ++n) qs.push_back(RandomUnitQuaternion(rng));
  for (const Quaternion& q : qs) {
    const Matrix3 m = q.ToRotationMatrix();
    const Eigen::Matrix3d e = Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()).toRotationMatrix();
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) EXPECT_NEAR(m[i][j], e(i, j), 4 * kEps);  // O(1) entries
    }
    // Shepperd's branches keep the round trip accurate near π too (sign-insensitive).
    EXPECT_LE(Quaternion::FromRotationMatrix(m).AngleTo(q), 8 * kEps) << testing::Str(q);
  }
}

TEST(Quaternion, RollPitchYawIsZYX) {
  std::mt19937_64 rng(24);
  std::uniform_real_distribution<double> u(-3.0, 3.0), up(-1.5, 1.5);
  for (int n = 0; n < 100; ++n) {
    const double roll = u(rng), pitch = up(rng), yaw = u(rng);
    const Quaternion q = Quaternion::FromRollPitchYaw(roll, pitch, yaw);
    // Independent: Eigen's angle-axis product Rz(yaw) Ry(pitch) Rx(roll).
    const Eigen::Quaterniond e = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                                 Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                                 Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX());
    EXPECT_LE(q.AngleTo(Quaternion(e.w(), e.x(), e.y(), e.z())), 8 * kEps);
    const RollPitchYaw rpy = q.ToRollPitchYaw();
    // Away from gimbal lock the angles come back to a few ulps of their size / cos(pitch).
    EXPECT_NEAR(rpy.roll, roll, 1e-13);
    EXPECT_NEAR(rpy.pitch, pitch, 1e-13);
    EXPECT_NEAR(rpy.yaw, yaw, 1e-13);
  }
}

TEST(Quaternion, RollPitchYawAtGimbalLockReproducesTheRotation) {
  for (double pitch : {kPi / 2, -kPi / 2}) {
    const Quaternion q = Quaternion::FromRollPitchYaw(0.3, pitch, -1.1);
    const RollPitchYaw rpy = q.ToRollPitchYaw();
    EXPECT_EQ(rpy.roll, 0.0);
    // Only yaw ∓ roll is defined there; the rotation must be reproduced (1e-7: the entries
    // used are round-off-sized near the singularity).
    EXPECT_LE(Quaternion::FromRollPitchYaw(rpy.roll, rpy.pitch, rpy.yaw).AngleTo(q), 1e-7);
  }
}

TEST(Quaternion, LogExpRoundTrip) {
  const Vector3 axis = Vector3(3, -1, 2).Normalized();
  for (double angle : {0.0, 1e-15, 1e-9, 1e-5, 1e-3, 0.7, 3.0, kPi - 1e-6}) {
    const Vector3 w = axis * angle;
    const Quaternion q = Quaternion::Exp(w);
    EXPECT_NEAR(q.Norm(), 1.0, 2 * kEps);
    EXPECT_TRUE(VectorNear(q.Log(), w, 4 * kEps * std::max(angle, 1e-300))) << angle;
    EXPECT_TRUE(VectorNear((-q).Log(), w, 4 * kEps * std::max(angle, 1e-300))) << angle;
    EXPECT_TRUE(QuaternionNear(q, Quaternion::FromAxisAngle(axis, angle), 2 * kEps)) << angle;
  }
}

TEST(Quaternion, SlerpShortestPathConstantSpeed) {
  std::mt19937_64 rng(25);
  for (int n = 0; n < 50; ++n) {
    const Quaternion a = RandomUnitQuaternion(rng), b = RandomUnitQuaternion(rng);
    EXPECT_TRUE(QuaternionNear(Quaternion::Slerp(a, b, 0), a, 0));
    EXPECT_LE(Quaternion::Slerp(a, b, 1).AngleTo(b), 4 * kEps);  // AngleTo rounds b†b
    const double total = a.AngleTo(b);                           // ≤ π: the short way
    for (double t : {0.1, 0.25, 0.5, 0.9}) {
      const Quaternion s = Quaternion::Slerp(a, b, t);
      // Constant angular speed on the shortest arc: angle(a, s) = t·total, angle(s, b) =
      // (1 − t)·total; 1e-14 covers the round-off of atan2 of O(1) values.
      EXPECT_NEAR(a.AngleTo(s), t * total, 1e-14);
      EXPECT_NEAR(s.AngleTo(b), (1 - t) * total, 1e-14);
      // Sign of b does not matter.
      EXPECT_LE(s.AngleTo(Quaternion::Slerp(a, -b, t)), 4 * kEps);
      // Eigen's slerp (also shortest path) agrees; 1e-14: its acos-based weights.
      const Eigen::Quaterniond e = Eigen::Quaterniond(a.w(), a.x(), a.y(), a.z())
                                       .slerp(t, Eigen::Quaterniond(b.w(), b.x(), b.y(), b.z()));
      EXPECT_LE(s.AngleTo(Quaternion(e.w(), e.x(), e.y(), e.z())), 1e-14);
    }
  }
}

TEST(Quaternion, SlerpOfTinyAngleKeepsIt) {
  const Quaternion a = Quaternion(0.3, -0.5, 0.1, 0.8).Normalized();
  const Quaternion b = a * Quaternion::FromAxisAngle(Vector3::UnitZ(), 1e-9);
  const Quaternion s = Quaternion::Slerp(a, b, 0.5);
  // 5e-10 rad must survive: relative accuracy of a few ulps of 1 rad-scale values.
  EXPECT_NEAR(a.AngleTo(s), 5e-10, 1e-15);
}

TEST(Quaternion, CanonicalSign) {
  EXPECT_TRUE(QuaternionNear(Quaternion(-0.5, 0.5, -0.5, 0.5).Canonicalized(),
                             Quaternion(0.5, -0.5, 0.5, -0.5), 0));
  EXPECT_TRUE(QuaternionNear(Quaternion(0, -1, 0, 0).Canonicalized(), Quaternion(0, 1, 0, 0), 0));
  EXPECT_TRUE(QuaternionNear(Quaternion(0, 0, -1, 0).Canonicalized(), Quaternion(0, 0, 1, 0), 0));
  EXPECT_TRUE(QuaternionNear(Quaternion(0, 0, 0, 1).Canonicalized(), Quaternion(0, 0, 0, 1), 0));
}

TEST(Quaternion, AngleToIsSignInsensitiveAndExactForTinyAngles) {
  const Quaternion a = Quaternion(0.1, 0.2, 0.3, 0.9).Normalized();
  const Quaternion b = a * Quaternion::FromAxisAngle(Vector3::UnitX(), 1e-9);
  EXPECT_NEAR(a.AngleTo(b), 1e-9, 1e-15);  // round-off of O(1) products: ~1e-16 absolute
  EXPECT_NEAR(a.AngleTo(-b), 1e-9, 1e-15);
}

}  // namespace
}  // namespace frametree
