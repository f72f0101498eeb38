#include "wire/write_batch.h"

#include <gtest/gtest.h>

#include <string>
#include <variant>

#include "tests/wire/wire_test_util.h"
#include "wire/transform.h"

namespace frametree::wire {
namespace {

WriteBatch SomeBatch() {
  WriteBatch batch;
  PutFrame root;
  root.name = "world";
  root.kind = FrameKind::kStatic;
  root.poses.push_back(PoseInput{std::nullopt, RigidTransform::Identity()});
  PutFrame arm;
  arm.name = "arm";
  arm.parent = "world";
  arm.kind = FrameKind::kDynamic;
  arm.poses.push_back(PoseInput{1'000, RigidTransform::FromTranslation(Vector3(1, 0, 0))});
  arm.poses.push_back(PoseInput{2'000, RigidTransform::FromTranslation(Vector3(2, 0, 0))});
  arm.ttl_ns = 5'000'000'000;
  arm.history = HistoryLimits{3'000'000'000, 50};
  MoveFrame move;
  move.name = "arm";
  move.delta = RigidTransform::FromTranslation(Vector3(0, 0, 1));
  move.side = MoveFrame::Side::kInFrame;
  move.stamp_ns = 3'000;
  batch.ops = {root, arm, move, DeleteFrame{"old", true}};
  batch.expected_revision = 9;
  batch.authority = "planner";
  return batch;
}

TEST(WireWriteBatch, PutFramesRoundTrips) {
  v1::PutFramesRequest request;
  ASSERT_TRUE(ToProto(SomeBatch(), &request).ok());
  std::vector<UnsetFields> unset;
  absl::StatusOr<WriteBatch> back = FromProto(request, RequestLimits{}, &unset);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(unset.empty());  // every field was set
  EXPECT_EQ(back->authority, "planner");
  EXPECT_EQ(back->expected_revision, 9);
  ASSERT_EQ(back->ops.size(), 4u);
  const auto& root = std::get<PutFrame>(back->ops[0]);
  EXPECT_EQ(root.name, "world");
  EXPECT_EQ(root.kind, FrameKind::kStatic);
  ASSERT_EQ(root.poses.size(), 1u);
  const auto& arm = std::get<PutFrame>(back->ops[1]);
  EXPECT_EQ(arm.parent, "world");
  EXPECT_EQ(arm.kind, FrameKind::kDynamic);
  ASSERT_EQ(arm.poses.size(), 2u);
  EXPECT_EQ(arm.poses[1].stamp_ns, 2'000);
  EXPECT_NEAR(arm.poses[1].X_PC.translation().x, 2, 1e-15);
  EXPECT_EQ(arm.ttl_ns, 5'000'000'000);
  ASSERT_TRUE(arm.history.has_value());
  EXPECT_EQ(arm.history->window_ns, 3'000'000'000);
  EXPECT_EQ(arm.history->max_samples, 50);
  const auto& move = std::get<MoveFrame>(back->ops[2]);
  EXPECT_EQ(move.side, MoveFrame::Side::kInFrame);
  EXPECT_EQ(move.stamp_ns, 3'000);
  EXPECT_NEAR(move.delta.translation().z, 1, 1e-15);
  const auto& del = std::get<DeleteFrame>(back->ops[3]);
  EXPECT_EQ(del.name, "old");
  EXPECT_TRUE(del.recursive);
}

TEST(WireWriteBatch, AStaticFrameTakesOnePose) {
  WriteBatch batch;
  PutFrame put;
  put.name = "base";
  put.poses.resize(2);
  batch.ops.push_back(put);
  v1::PutFramesRequest request;
  EXPECT_EQ(ToProto(batch, &request).code(), absl::StatusCode::kInvalidArgument);
}

TEST(WireWriteBatch, UnsetFieldsAreListedAndResolvedAgainstTheStoredFrame) {
  v1::PutFramesRequest request;
  v1::UpsertFrame* upsert = request.add_operations()->mutable_upsert();
  upsert->set_name("world");  // no parent, no kind, no pose: keeps what is stored
  std::vector<UnsetFields> unset;
  absl::StatusOr<WriteBatch> batch = FromProto(request, RequestLimits{}, &unset);
  ASSERT_TRUE(batch.ok()) << batch.status();
  ASSERT_EQ(unset.size(), 1u);
  EXPECT_TRUE(unset[0].parent);
  EXPECT_TRUE(unset[0].kind);
  FrameTree tree;
  ResolveUnset(*tree.snapshot(), tree.options().default_history, unset, *batch);
  EXPECT_EQ(std::get<PutFrame>(batch->ops[0]).parent, "");  // a new frame: a root
}

TEST(WireWriteBatch, BatchShapeChecks) {
  EXPECT_TRUE(InvalidAt(FromProto(v1::PutFramesRequest(), RequestLimits{}), "operations"));
  v1::PutFramesRequest request;
  request.add_operations();
  EXPECT_TRUE(InvalidAt(FromProto(request, RequestLimits{}), "operations[0]"));
  v1::PutFramesRequest three;
  for (const char* name : {"a", "b", "c"}) three.add_operations()->mutable_upsert()->set_name(name);
  RequestLimits limits;
  limits.max_batch_operations = 2;
  absl::StatusOr<WriteBatch> over = FromProto(three, limits);
  EXPECT_EQ(over.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(FieldOf(over.status()), "operations");
  v1::PutFramesRequest twice;
  twice.add_operations()->mutable_upsert()->set_name("a");
  twice.add_operations()->mutable_delete_()->set_name("a");
  EXPECT_TRUE(InvalidAt(FromProto(twice, RequestLimits{}), "operations[1].delete.name", "a"));
  v1::PutFramesRequest long_authority = three;
  long_authority.set_authority(std::string(257, 'x'));
  EXPECT_TRUE(InvalidAt(FromProto(long_authority, RequestLimits{}), "authority"));
  v1::PutFramesRequest negative = three;
  negative.mutable_expected_revision()->set_value(-1);
  EXPECT_TRUE(InvalidAt(FromProto(negative, RequestLimits{}), "expected_revision"));
}

TEST(WireWriteBatch, UpsertChecksNameTheFrame) {
  v1::PutFramesRequest request;
  v1::UpsertFrame* arm = request.add_operations()->mutable_upsert();
  arm->set_name("arm");
  arm->set_kind(v1::FRAME_KIND_DYNAMIC);
  arm->add_samples()->mutable_pose()->mutable_rotation_translation()->mutable_rotation()->set_w(1);
  arm->add_samples()->mutable_pose()->mutable_rotation_translation()->mutable_rotation()->set_w(5);
  EXPECT_TRUE(InvalidAt(FromProto(request, RequestLimits{}),
                        "operations[0].upsert.samples[1].pose.rotation_translation.rotation",
                        "arm"));
  RequestLimits limits;
  limits.max_samples_per_frame_op = 1;
  EXPECT_EQ(FieldOf(FromProto(request, limits).status()), "operations[0].upsert.samples");
  arm->clear_samples();
  arm->mutable_pose()->mutable_rotation_translation()->mutable_rotation()->set_w(1);
  EXPECT_TRUE(InvalidAt(FromProto(request, RequestLimits{}), "operations[0].upsert.pose", "arm"));
  arm->clear_pose();
  arm->set_kind(v1::FRAME_KIND_STATIC);
  arm->set_max_samples(4);
  EXPECT_TRUE(InvalidAt(FromProto(request, RequestLimits{}), "operations[0].upsert", "arm"));
  arm->set_kind(v1::FRAME_KIND_DYNAMIC);
  arm->set_max_samples(0);
  EXPECT_TRUE(
      InvalidAt(FromProto(request, RequestLimits{}), "operations[0].upsert.max_samples", "arm"));
}

TEST(WireWriteBatch, MoveChecks) {
  v1::PutFramesRequest request;
  v1::MoveFrame* move = request.add_operations()->mutable_move();
  move->set_name("arm");
  move->mutable_delta()->mutable_rotation_translation()->mutable_rotation()->set_w(1);
  EXPECT_TRUE(
      InvalidAt(FromProto(request, RequestLimits{}), "operations[0].move.expressed_in", "arm"));
  move->set_expressed_in(v1::MoveFrame::EXPRESSED_IN_PARENT);
  EXPECT_TRUE(FromProto(request, RequestLimits{}).ok());
  move->mutable_stamp()->set_nanos(-2);
  EXPECT_TRUE(InvalidAt(FromProto(request, RequestLimits{}), "operations[0].move.stamp", "arm"));
}

TEST(WireWriteBatch, DeleteFramesRequest) {
  v1::DeleteFramesRequest request;
  request.add_names("a");
  request.add_names("b");
  request.set_recursive(true);
  absl::StatusOr<WriteBatch> batch = FromProto(request, RequestLimits{});
  ASSERT_TRUE(batch.ok()) << batch.status();
  ASSERT_EQ(batch->ops.size(), 2u);
  EXPECT_EQ(std::get<DeleteFrame>(batch->ops[1]).name, "b");
  EXPECT_TRUE(std::get<DeleteFrame>(batch->ops[1]).recursive);
  request.add_names("a");
  EXPECT_TRUE(InvalidAt(FromProto(request, RequestLimits{}), "names[2]", "a"));
  EXPECT_TRUE(InvalidAt(FromProto(v1::DeleteFramesRequest(), RequestLimits{}), "names"));
}

}  // namespace
}  // namespace frametree::wire
