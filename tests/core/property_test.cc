// Group properties (Sophus/manif style) over the fixed hard samples plus seeded random ones.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "frametree/core/rigid_transform.h"
#include "test_util.h"

namespace frametree {
namespace {

using testing::kEps;
using testing::RandomVector;
using testing::RawPose;
using testing::Samples;
using testing::ToTransform;
using testing::TransformNear;
using testing::VectorNear;

// Translation tolerance for a result whose coordinates are of size `scale`: products of unit
// quaternions and translations lose a few ulps of the largest coordinate involved.
double TransTol(double scale) { return 64 * kEps * std::max(1.0, scale); }
constexpr double kRotTol = 16 * kEps;  // a few ulps of O(1) quaternion components

class Property : public ::testing::Test {
 protected:
  const std::vector<RawPose> samples_ = Samples(40);
};

double Size(const RigidTransform& X) { return X.translation().Norm(); }

TEST_F(Property, InverseComposesToIdentity) {
  for (const RawPose& p : samples_) {
    const RigidTransform X = ToTransform(p);
    EXPECT_TRUE(
        TransformNear(X * X.Inverse(), RigidTransform::Identity(), kRotTol, TransTol(Size(X))))
        << p.name;
    EXPECT_TRUE(
        TransformNear(X.Inverse() * X, RigidTransform::Identity(), kRotTol, TransTol(Size(X))))
        << p.name;
    EXPECT_TRUE(testing::SameDualQuaternion(X.Inverse().Inverse(), X)) << p.name;
  }
}

TEST_F(Property, IdentityIsNeutral) {
  for (const RawPose& p : samples_) {
    const RigidTransform X = ToTransform(p);
    // Products with exact 1s and 0s are exact.
    EXPECT_TRUE(testing::SameDualQuaternion(X * RigidTransform::Identity(), X)) << p.name;
    EXPECT_TRUE(testing::SameDualQuaternion(RigidTransform::Identity() * X, X)) << p.name;
  }
}

TEST_F(Property, CompositionIsAssociative) {
  for (const RawPose& a : samples_) {
    for (const RawPose& b : samples_) {
      const RigidTransform A = ToTransform(a), B = ToTransform(b);
      const RigidTransform C = ToTransform(samples_[(&a - &samples_[0]) * 7 % samples_.size()]);
      const double scale = Size(A) + Size(B) + Size(C);
      EXPECT_TRUE(TransformNear((A * B) * C, A * (B * C), kRotTol, TransTol(scale)))
          << a.name << " " << b.name;
    }
  }
}

TEST_F(Property, ActionIsConsistentWithComposition) {
  std::mt19937_64 rng(51);
  for (const RawPose& a : samples_) {
    for (const RawPose& b : samples_) {
      const RigidTransform A = ToTransform(a), B = ToTransform(b);
      const Vector3 p = RandomVector(rng, 10);
      const double scale = Size(A) + Size(B) + 10;
      EXPECT_TRUE(VectorNear((A * B) * p, A * (B * p), TransTol(scale))) << a.name << " " << b.name;
    }
  }
}

TEST_F(Property, ActionPreservesDistances) {
  std::mt19937_64 rng(52);
  for (const RawPose& a : samples_) {
    const RigidTransform A = ToTransform(a);
    const Vector3 p = RandomVector(rng, 10), q = RandomVector(rng, 10);
    // The difference of two images loses ulps of the image size (up to 1.7e6 m).
    EXPECT_NEAR((A * p - A * q).Norm(), (p - q).Norm(), TransTol(Size(A) + 20)) << a.name;
    // Directions: rotation alone.
    EXPECT_NEAR(A.RotateVector(p).Norm(), p.Norm(), TransTol(20)) << a.name;
  }
}

TEST_F(Property, DoubleCoverGivesTheSameTransform) {
  std::mt19937_64 rng(53);
  for (const RawPose& a : samples_) {
    const RigidTransform X = RigidTransform::FromRotationTranslation(a.q, a.t);
    const RigidTransform Y = RigidTransform::FromRotationTranslation(-a.q, a.t);
    EXPECT_TRUE(testing::SameDualQuaternion(X, Y, /*allow_negation=*/true)) << a.name;
    EXPECT_TRUE(X.IsApprox(Y, 4 * kEps, 0)) << a.name;  // AngleTo rounds r_X† r_Y
    const Vector3 p = RandomVector(rng, 10);
    EXPECT_TRUE(VectorNear(X * p, Y * p, 0)) << a.name;
    // −Q from the raw dual quaternion is accepted and acts identically.
    absl::StatusOr<RigidTransform> Z = RigidTransform::FromDualQuaternion(-X.dual_quaternion());
    ASSERT_TRUE(Z.ok());
    EXPECT_TRUE(VectorNear(*Z * p, X * p, TransTol(Size(X) + 10))) << a.name;
    EXPECT_TRUE(testing::SameDualQuaternion(X.Canonicalized(), Y.Canonicalized())) << a.name;
  }
}

TEST_F(Property, ExpOfLogIsIdentityMap) {
  for (const RawPose& a : samples_) {
    const RigidTransform X = ToTransform(a);
    // Next to π the axis is ill-conditioned (error ~ eps/(π − θ)); exactly π is exact.
    EXPECT_TRUE(TransformNear(RigidTransform::Exp(X.Log()), X, 1e-15, TransTol(Size(X)) * 4))
        << a.name;
  }
}

TEST_F(Property, ScLerpEndpoints) {
  for (const RawPose& a : samples_) {
    for (const RawPose& b : samples_) {
      const RigidTransform A = ToTransform(a), B = ToTransform(b);
      EXPECT_TRUE(testing::SameDualQuaternion(RigidTransform::ScLerp(A, B, 0), A));
      EXPECT_TRUE(testing::SameDualQuaternion(RigidTransform::ScLerp(A, B, 1), B));
      // Near 1 the screw reaches B continuously (the τ = 1 shortcut is not hiding a jump).
      const double scale = Size(A) + Size(B);
      EXPECT_TRUE(TransformNear(RigidTransform::ScLerp(A, B, 1 - 1e-12), B, 1e-11,
                                1e-10 * std::max(1.0, scale)))
          << a.name << " " << b.name;
    }
  }
}

TEST_F(Property, ScLerpHasConstantScrewSpeed) {
  for (const RawPose& a : samples_) {
    for (const RawPose& b : samples_) {
      const RigidTransform A = ToTransform(a), B = ToTransform(b);
      if (A.RotationAngleTo(B) > 3.1) continue;  // the screw axis is ill-defined at π
      // Every step S(k/4)⁻¹ S((k+1)/4) is the same quarter screw (A⁻¹B)^¼.
      const RigidTransform quarter = (A.Inverse() * B).Power(0.25);
      const double scale = Size(A) + Size(B);
      for (int k = 0; k < 4; ++k) {
        const RigidTransform step = RigidTransform::ScLerp(A, B, k / 4.0).Inverse() *
                                    RigidTransform::ScLerp(A, B, (k + 1) / 4.0);
        // The relative step mixes coordinates of size `scale`: tolerance in ulps of it.
        EXPECT_TRUE(TransformNear(step, quarter, 1e-14, 1e-13 * std::max(1.0, scale)))
            << a.name << " " << b.name << " k=" << k;
      }
    }
  }
}

TEST_F(Property, ScLerpIgnoresSigns) {
  for (const RawPose& a : samples_) {
    const RigidTransform A = ToTransform(a);
    const RigidTransform B = ToTransform(samples_[(&a - &samples_[0] + 5) % samples_.size()]);
    const RigidTransform Bm = *RigidTransform::FromDualQuaternion(-B.dual_quaternion());
    const double scale = Size(A) + Size(B);
    EXPECT_TRUE(TransformNear(RigidTransform::ScLerp(A, B, 0.3), RigidTransform::ScLerp(A, Bm, 0.3),
                              1e-15, 1e-14 * std::max(1.0, scale)))
        << a.name;
  }
}

}  // namespace
}  // namespace frametree
