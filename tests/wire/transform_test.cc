#include "wire/transform.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "tests/wire/wire_test_util.h"

namespace frametree::wire {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

RigidTransform SomePose() {
  return RigidTransform::FromRotationTranslation(Quaternion(0.9, 0.1, -0.3, 0.2),
                                                 Vector3(1.5, -2.0, 0.25));
}

void ExpectNear(const RigidTransform& a, const RigidTransform& b) {
  EXPECT_TRUE(a.IsApprox(b, 1e-12, 1e-12))
      << "angle " << a.RotationAngleTo(b) << " distance " << a.TranslationDistanceTo(b);
}

TEST(WireTransform, Vector3RoundTrips) {
  v1::Vector3 proto;
  ToProto(Vector3(1, -2, 3.5), &proto);
  absl::StatusOr<Vector3> back = FromProto(proto, "translation");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->x, 1);
  EXPECT_EQ(back->y, -2);
  EXPECT_EQ(back->z, 3.5);
}

TEST(WireTransform, Vector3MustBeFinite) {
  for (double bad : {kNaN, kInf, -kInf}) {
    v1::Vector3 proto;
    proto.set_y(bad);
    EXPECT_TRUE(InvalidAt(FromProto(proto, "p"), "p"));
  }
}

TEST(WireTransform, QuaternionRoundTrips) {
  v1::Quaternion proto;
  ToProto(Quaternion(0.5, -0.5, 0.5, -0.5), &proto);
  const Quaternion raw = FromProto(proto);
  EXPECT_EQ(raw.w(), 0.5);
  EXPECT_EQ(raw.z(), -0.5);
  absl::StatusOr<Quaternion> checked = RotationFromProto(proto, "rotation");
  ASSERT_TRUE(checked.ok()) << checked.status();
  EXPECT_NEAR(checked->x(), -0.5, 1e-15);
}

TEST(WireTransform, RotationChecks) {
  v1::Quaternion zero;
  EXPECT_TRUE(InvalidAt(RotationFromProto(zero, "r"), "r"));
  v1::Quaternion nan;
  nan.set_w(kNaN);
  EXPECT_TRUE(InvalidAt(RotationFromProto(nan, "r"), "r"));
  v1::Quaternion long_one;
  long_one.set_w(1.1);
  EXPECT_TRUE(InvalidAt(RotationFromProto(long_one, "r"), "r"));
  // Within the tolerance it is accepted and re-normalised.
  v1::Quaternion nearly;
  nearly.set_w(1 + RigidTransform::kUnitNormTolerance / 2);
  absl::StatusOr<Quaternion> q = RotationFromProto(nearly, "r");
  ASSERT_TRUE(q.ok()) << q.status();
  EXPECT_DOUBLE_EQ(q->w(), 1.0);
}

// The checked read (a client's request) and the trusting one (a server's event) agree.
void ExpectBothReadsGiveSomePose(const v1::TransformInput& proto) {
  absl::StatusOr<RigidTransform> checked = FromProto(proto, "pose");
  ASSERT_TRUE(checked.ok()) << checked.status();
  ExpectNear(*checked, SomePose());
  absl::StatusOr<RigidTransform> trusted = FromProto(proto);
  ASSERT_TRUE(trusted.ok()) << trusted.status();
  ExpectNear(*trusted, SomePose());
}

TEST(WireTransform, TransformInputRoundTrips) {
  v1::TransformInput proto;
  ToProto(SomePose(), &proto);
  ASSERT_TRUE(proto.has_rotation_translation());
  ExpectBothReadsGiveSomePose(proto);
}

TEST(WireTransform, TransformInputAsDualQuaternion) {
  const RigidTransform X = SomePose();
  const DualQuaternion& q = X.dual_quaternion();
  v1::TransformInput proto;
  ToProto(q.real(), proto.mutable_dual_quaternion()->mutable_real());
  ToProto(q.dual(), proto.mutable_dual_quaternion()->mutable_dual());
  ExpectBothReadsGiveSomePose(proto);
}

TEST(WireTransform, TransformInputChecksNameTheLeaf) {
  v1::TransformInput unset;
  EXPECT_TRUE(
      InvalidAt(FromProto(unset, "operations[0].upsert.pose"), "operations[0].upsert.pose"));
  v1::TransformInput no_rotation;
  no_rotation.mutable_rotation_translation()->mutable_translation()->set_x(1);
  EXPECT_TRUE(InvalidAt(FromProto(no_rotation, "pose"), "pose.rotation_translation.rotation"));
  v1::TransformInput bad_rotation;
  bad_rotation.mutable_rotation_translation()->mutable_rotation()->set_w(2);
  EXPECT_TRUE(InvalidAt(FromProto(bad_rotation, "pose"), "pose.rotation_translation.rotation"));
  v1::TransformInput bad_translation;
  bad_translation.mutable_rotation_translation()->mutable_rotation()->set_w(1);
  bad_translation.mutable_rotation_translation()->mutable_translation()->set_z(kInf);
  EXPECT_TRUE(
      InvalidAt(FromProto(bad_translation, "pose"), "pose.rotation_translation.translation"));
  v1::TransformInput dq_nan;
  dq_nan.mutable_dual_quaternion()->mutable_real()->set_w(1);
  dq_nan.mutable_dual_quaternion()->mutable_dual()->set_x(kNaN);
  EXPECT_TRUE(InvalidAt(FromProto(dq_nan, "pose"), "pose.dual_quaternion"));
  v1::TransformInput dq_zero;
  dq_zero.mutable_dual_quaternion()->mutable_dual()->set_x(1);
  EXPECT_TRUE(InvalidAt(FromProto(dq_zero, "pose"), "pose.dual_quaternion.real"));
  v1::TransformInput dq_not_rigid;  // r.d != 0
  dq_not_rigid.mutable_dual_quaternion()->mutable_real()->set_w(1);
  dq_not_rigid.mutable_dual_quaternion()->mutable_dual()->set_w(0.5);
  EXPECT_TRUE(InvalidAt(FromProto(dq_not_rigid, "pose"), "pose.dual_quaternion"));
}

TEST(WireTransform, ReplyTransformIsCanonicalInBothForms) {
  // -q is the same transform; the reply carries the one with w >= 0.
  const RigidTransform X = SomePose();
  const RigidTransform flipped = RigidTransform::FromRotationTranslation(
      Quaternion(-0.9, -0.1, 0.3, -0.2), Vector3(1.5, -2.0, 0.25));
  v1::Transform proto;
  ToProto(flipped, &proto);
  EXPECT_GT(proto.dual_quaternion().real().w(), 0);
  EXPECT_EQ(proto.rotation().w(), proto.dual_quaternion().real().w());
  EXPECT_NEAR(proto.translation().x(), 1.5, 1e-12);
  EXPECT_NEAR(proto.translation().y(), -2.0, 1e-12);
  EXPECT_NEAR(proto.translation().z(), 0.25, 1e-12);
  absl::StatusOr<RigidTransform> back = FromProto(proto);
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectNear(*back, X);
}

TEST(WireTransform, ReplyWithoutValueIsInternal) {
  EXPECT_EQ(FromProto(v1::Transform()).status().code(), absl::StatusCode::kInternal);
}

}  // namespace
}  // namespace frametree::wire
