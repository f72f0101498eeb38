#include "wire/packed.h"

#include <gtest/gtest.h>

#include <limits>
#include <vector>

#include "tests/wire/wire_test_util.h"
#include "wire/transform.h"

namespace frametree::wire {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

v1::ApplyRequest Request(std::vector<double> points, std::vector<double> vectors) {
  v1::ApplyRequest request;
  for (double v : points) request.add_points(v);
  for (double v : vectors) request.add_vectors(v);
  return request;
}

TEST(WirePacked, TriplesRoundTrip) {
  const std::vector<Vector3> in = {Vector3(1, 2, 3), Vector3(-4, 5.5, 6)};
  PackedDoubles packed;
  AppendTriples(in, &packed);
  ASSERT_EQ(packed.size(), 6);
  EXPECT_EQ(packed[3], -4);
  const std::vector<Vector3> out = Triples(packed);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[1].y, 5.5);
  EXPECT_EQ(out[0].z, 3);
}

TEST(WirePacked, TriplesDropsAPartialTriple) {
  PackedDoubles packed;
  for (double v : {1.0, 2.0, 3.0, 4.0}) packed.Add(v);
  EXPECT_EQ(Triples(packed).size(), 1u);
}

TEST(WirePacked, WellFormedArraysPass) {
  EXPECT_TRUE(CheckApplyArrays(Request({1, 2, 3, 4, 5, 6}, {0, 0, 1})).ok());
  EXPECT_TRUE(CheckApplyArrays(Request({}, {})).ok());
}

TEST(WirePacked, CountMustBeAWholeNumberOfTriples) {
  EXPECT_TRUE(InvalidAt(CheckApplyArrays(Request({1, 2, 3, 4}, {})), "points"));
  EXPECT_TRUE(InvalidAt(CheckApplyArrays(Request({}, {1, 2})), "vectors"));
  EXPECT_TRUE(InvalidAt(CheckTriples(Request({1}, {}).points(), "points"), "points"));
}

TEST(WirePacked, EveryNumberMustBeFiniteAndTheFirstBadOneIsNamed) {
  EXPECT_TRUE(InvalidAt(CheckApplyArrays(Request({1, 2, 3, 4, kNaN, 6}, {})), "points[4]"));
  EXPECT_TRUE(
      InvalidAt(CheckApplyArrays(Request({}, {std::numeric_limits<double>::infinity(), 0, 0})),
                "vectors[0]"));
}

TEST(WirePacked, CountsAreCheckedBeforeFiniteness) {
  // Points hold a NaN, vectors a partial triple: the count error of vectors comes first.
  EXPECT_TRUE(InvalidAt(CheckApplyArrays(Request({kNaN, 0, 0}, {1})), "vectors"));
}

TEST(WirePacked, PosesAreCheckedByIndex) {
  v1::ApplyRequest request;
  ToProto(RigidTransform::FromTranslation(Vector3(1, 0, 0)), request.add_poses());
  ToProto(RigidTransform::Identity(), request.add_poses());
  absl::StatusOr<std::vector<RigidTransform>> poses = PosesFromProto(request);
  ASSERT_TRUE(poses.ok()) << poses.status();
  ASSERT_EQ(poses->size(), 2u);
  EXPECT_NEAR(poses->at(0).translation().x, 1, 1e-15);
  request.mutable_poses(1)->mutable_rotation_translation()->mutable_rotation()->set_w(3);
  EXPECT_TRUE(InvalidAt(PosesFromProto(request), "poses[1].rotation_translation.rotation"));
}

}  // namespace
}  // namespace frametree::wire
