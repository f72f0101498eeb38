// Service tests: every RPC and every error code of frametree.v1.FrameTree, through a real gRPC
// channel to the real server assembly (in-process).
#include <grpcpp/generic/generic_stub.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <future>
#include <limits>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "frametree_service_fixture.h"
#include "service_test_util.h"

namespace frametree::testing {
namespace {

// ------------------------------------------------------------------------------- writes

TEST_F(FrameTreeServiceTest, PutFramesReturnsConsecutiveRevisions) {
  EXPECT_EQ(PutSmallTree(), 1);
  v1::PutFramesResponse response;
  v1::PutFramesRequest request;
  *request.add_operations() = Static("tool", "arm", Translation(0, 0, 1));
  EXPECT_GRPC_OK(Put(request, &response));
  EXPECT_EQ(response.revision(), 2);
  EXPECT_EQ(response.commit_time().seconds(), now_ns_ / 1'000'000'000);
}

TEST_F(FrameTreeServiceTest, InvalidInputIsRejectedAndTreeUnchanged) {
  PutSmallTree();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  struct Case {
    const char* what;
    v1::FrameOperation op;
    const char* message;
  };
  v1::FrameOperation unset_rotation = Static("x", "world", Translation(0, 0, 0));
  unset_rotation.mutable_upsert()->mutable_pose()->mutable_rotation_translation()->clear_rotation();
  v1::FrameOperation zero_rotation = Static("x", "world", Pose(0, 0, 0, 0, 0, 0, 0));
  v1::FrameOperation non_unit = Static("x", "world", Pose(1.1, 0, 0, 0, 0, 0, 0));
  v1::FrameOperation nan_t = Static("x", "world", Translation(nan, 0, 0));
  v1::FrameOperation inf_q = Static("x", "world", Pose(inf, 0, 0, 0, 0, 0, 0));
  v1::FrameOperation bad_name = Static("/x", "world", Translation(0, 0, 0));
  v1::FrameOperation double_slash = Static("a//b", "world", Translation(0, 0, 0));
  v1::FrameOperation bad_char = Static("a b", "world", Translation(0, 0, 0));
  v1::FrameOperation bad_parent = Static("x", "wor ld", Translation(0, 0, 0));
  v1::FrameOperation no_pose = Static("x", "world", Translation(0, 0, 0));
  no_pose.mutable_upsert()->clear_pose();
  v1::FrameOperation unknown_kind = Static("x", "world", Translation(0, 0, 0));
  unknown_kind.mutable_upsert()->set_kind(static_cast<v1::FrameKind>(42));
  v1::FrameOperation static_samples = Dynamic("x", "world", 5, Translation(0, 0, 0));
  static_samples.mutable_upsert()->set_kind(v1::FRAME_KIND_STATIC);
  v1::FrameOperation bad_stamp = Dynamic("x", "world", 5, Translation(0, 0, 0));
  bad_stamp.mutable_upsert()->mutable_samples(0)->mutable_stamp()->set_nanos(1'000'000'000);
  v1::FrameOperation huge_stamp = Dynamic("x", "world", 5, Translation(0, 0, 0));
  huge_stamp.mutable_upsert()->mutable_samples(0)->mutable_stamp()->set_seconds(1LL << 40);
  v1::FrameOperation raw_dq;
  raw_dq.mutable_upsert()->set_name("x");
  raw_dq.mutable_upsert()->set_parent("world");
  raw_dq.mutable_upsert()->set_kind(v1::FRAME_KIND_STATIC);
  auto* dq = raw_dq.mutable_upsert()->mutable_pose()->mutable_dual_quaternion();
  dq->mutable_real()->set_w(1);
  dq->mutable_dual()->set_w(0.5);  // r·d = 0.5: not a rigid transform
  v1::FrameOperation empty_op;
  v1::FrameOperation bad_move;
  bad_move.mutable_move()->set_name("base");
  *bad_move.mutable_move()->mutable_delta() = Translation(1, 0, 0);

  const std::vector<Case> cases = {
      {"unset rotation", unset_rotation, "rotation: unset"},
      {"zero rotation", zero_rotation, "all zeros"},
      {"non-unit rotation", non_unit, "not a unit quaternion"},
      {"NaN translation", nan_t, "not finite"},
      {"Inf rotation", inf_q, "NaN or infinite"},
      {"leading slash", bad_name, "'/'"},
      {"double slash", double_slash, "//"},
      {"bad character", bad_char, "operations[0].upsert.name"},
      {"bad parent", bad_parent, "operations[0].upsert.parent"},
      {"static without pose", no_pose, "needs its pose"},
      {"unknown kind", unknown_kind, "unknown FrameKind value 42"},
      {"static with samples", static_samples, "not samples"},
      {"nanos out of range", bad_stamp, "nanos must be within"},
      {"stamp beyond int64 ns", huge_stamp, "outside the range"},
      {"r.d != 0", raw_dq, "dual_quaternion"},
      {"no operation", empty_op, "no operation set"},
      {"move without side", bad_move, "expressed_in"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    v1::PutFramesRequest request;
    *request.add_operations() = c.op;
    EXPECT_GRPC_ERROR(Put(request), StatusCode::INVALID_ARGUMENT, c.message);
  }
  EXPECT_EQ(Revision(), 1);
  v1::ListFramesResponse list;
  grpc::ClientContext context;
  EXPECT_GRPC_OK(stub_->ListFrames(&context, {}, &list));
  EXPECT_EQ(list.frames_size(), 4);
}

TEST_F(FrameTreeServiceTest, ErrorDetailNamesFieldAndFrame) {
  PutSmallTree();
  v1::PutFramesRequest request;
  *request.add_operations() = Static("ok", "world", Translation(0, 0, 0));
  *request.add_operations() = Static("x", "world", Pose(2, 0, 0, 0, 0, 0, 0));
  grpc::Status status = Put(request);
  ASSERT_EQ(status.error_code(), StatusCode::INVALID_ARGUMENT);
  v1::ErrorDetail detail = DetailOf(status);
  EXPECT_EQ(detail.field(), "operations[1].upsert.pose.rotation_translation.rotation");
  EXPECT_EQ(detail.frame(), "x");
  EXPECT_EQ(detail.code(), static_cast<int>(StatusCode::INVALID_ARGUMENT));
  EXPECT_NE(status.error_message().find("frame 'x'"), std::string::npos);
}

TEST_F(FrameTreeServiceTest, BatchIsAtomic) {
  PutSmallTree();
  v1::PutFramesRequest request;
  *request.add_operations() = Static("good", "world", Translation(0, 0, 0));
  *request.add_operations() = Static("orphan", "no_such_parent", Translation(0, 0, 0));
  EXPECT_GRPC_ERROR(Put(request), StatusCode::NOT_FOUND, "no_such_parent");
  v1::GetFrameRequest get;
  get.set_name("good");
  v1::GetFrameResponse frame;
  grpc::ClientContext context;
  EXPECT_GRPC_ERROR(stub_->GetFrame(&context, get, &frame), StatusCode::NOT_FOUND, "good");
  EXPECT_EQ(Revision(), 1);
}

TEST_F(FrameTreeServiceTest, EmptyDuplicateAndOversizedBatches) {
  PutSmallTree();
  EXPECT_GRPC_ERROR(Put(v1::PutFramesRequest{}), StatusCode::INVALID_ARGUMENT, "empty batch");
  v1::PutFramesRequest twice;
  *twice.add_operations() = Static("x", "world", Translation(0, 0, 0));
  *twice.add_operations() = Static("x", "world", Translation(1, 0, 0));
  EXPECT_GRPC_ERROR(Put(twice), StatusCode::INVALID_ARGUMENT, "twice");

  server::ServerOptions options;
  options.service.limits.max_batch_operations = 3;
  options.service.max_frames = 4;
  StartServer(options);
  v1::PutFramesRequest big;
  for (int i = 0; i < 4; ++i) *big.add_operations() = Root("r" + std::to_string(i));
  EXPECT_GRPC_ERROR(Put(big), StatusCode::RESOURCE_EXHAUSTED, "limit of 3");
  big.mutable_operations()->RemoveLast();
  EXPECT_GRPC_OK(Put(big));
  v1::PutFramesRequest more;
  *more.add_operations() = Root("r3");
  *more.add_operations() = Root("r4");
  EXPECT_GRPC_ERROR(Put(more), StatusCode::RESOURCE_EXHAUSTED, "--max_frames");
}

TEST_F(FrameTreeServiceTest, ExpectedRevisionIsCompareAndSet) {
  PutSmallTree();
  v1::PutFramesRequest request;
  *request.add_operations() = Static("x", "world", Translation(0, 0, 0));
  request.mutable_expected_revision()->set_value(7);
  grpc::Status status = Put(request);
  EXPECT_GRPC_ERROR(status, StatusCode::ABORTED, "7");
  EXPECT_EQ(DetailOf(status).revision(), 1);
  request.mutable_expected_revision()->set_value(1);
  v1::PutFramesResponse response;
  EXPECT_GRPC_OK(Put(request, &response));
  EXPECT_EQ(response.revision(), 2);
}

TEST_F(FrameTreeServiceTest, ReparentCycleIsFailedPrecondition) {
  PutSmallTree();
  EXPECT_GRPC_ERROR(Put(Static("base", "arm", Translation(0, 0, 0))),
                    StatusCode::FAILED_PRECONDITION, "base");
  EXPECT_GRPC_ERROR(Put(Static("base", "base", Translation(0, 0, 0))),
                    StatusCode::FAILED_PRECONDITION, "base");
}

TEST_F(FrameTreeServiceTest, MoveComposesInParentOrInFrame) {
  PutSmallTree();
  // arm: X_BA = (Rz90, (1,0,0)). Move by a translation (0,1,0) in the parent: t += (0,1,0).
  v1::PutFramesRequest request;
  v1::FrameOperation op;
  op.mutable_move()->set_name("arm");
  *op.mutable_move()->mutable_delta() = Translation(0, 1, 0);
  op.mutable_move()->set_expressed_in(v1::MoveFrame::EXPRESSED_IN_PARENT);
  *request.add_operations() = op;
  // then in the frame itself: its own x axis is the parent's y axis, so t += (0,1,0) again.
  op.mutable_move()->set_expressed_in(v1::MoveFrame::EXPRESSED_IN_FRAME);
  *op.mutable_move()->mutable_delta() = Translation(1, 0, 0);
  *request.add_operations() = op;
  EXPECT_GRPC_OK(Put(request));
  v1::LookupResponse X_BA;
  EXPECT_GRPC_OK(Lookup("base", "arm", &X_BA));
  EXPECT_NEAR(X_BA.transform().translation().x(), 1, kTol);
  EXPECT_NEAR(X_BA.transform().translation().y(), 2, kTol);
  EXPECT_NEAR(X_BA.transform().translation().z(), 0, kTol);
}

TEST_F(FrameTreeServiceTest, DeleteFramesNeedsRecursiveForChildren) {
  PutSmallTree();
  v1::DeleteFramesRequest request;
  request.add_names("base");
  v1::DeleteFramesResponse response;
  {
    grpc::ClientContext context;
    EXPECT_GRPC_ERROR(stub_->DeleteFrames(&context, request, &response),
                      StatusCode::FAILED_PRECONDITION, "recursive");
  }
  request.set_recursive(true);
  {
    grpc::ClientContext context;
    EXPECT_GRPC_OK(stub_->DeleteFrames(&context, request, &response));
  }
  EXPECT_EQ(response.revision(), 2);
  std::vector<std::string> deleted(response.deleted().begin(), response.deleted().end());
  std::sort(deleted.begin(), deleted.end());
  EXPECT_EQ(deleted, (std::vector<std::string>{"arm", "base"}));
  v1::LookupResponse lookup;
  EXPECT_GRPC_ERROR(Lookup("world", "arm", &lookup), StatusCode::NOT_FOUND, "arm");
  {
    grpc::ClientContext context;
    v1::DeleteFramesRequest empty;
    EXPECT_GRPC_ERROR(stub_->DeleteFrames(&context, empty, &response), StatusCode::INVALID_ARGUMENT,
                      "names");
  }
}

// ------------------------------------------------------------------------------- reads

TEST_F(FrameTreeServiceTest, LookupComposesThroughCommonAncestor) {
  PutSmallTree();
  v1::LookupResponse X_WA;
  EXPECT_GRPC_OK(Lookup("world", "arm", &X_WA));
  EXPECT_EQ(X_WA.revision(), 1);
  // X_WA = X_WB X_BA: rotation Rz90, translation (1,2,3) + (1,0,0).
  EXPECT_NEAR(X_WA.transform().translation().x(), 2, kTol);
  EXPECT_NEAR(X_WA.transform().translation().y(), 2, kTol);
  EXPECT_NEAR(X_WA.transform().translation().z(), 3, kTol);
  EXPECT_NEAR(X_WA.transform().rotation().w(), std::sqrt(0.5), kTol);
  EXPECT_NEAR(X_WA.transform().rotation().z(), std::sqrt(0.5), kTol);
  // Both forms describe the same transform: t = 2 d r†; here d = ½ t r.
  const auto& r = X_WA.transform().dual_quaternion().real();
  const auto& d = X_WA.transform().dual_quaternion().dual();
  EXPECT_NEAR(r.w(), X_WA.transform().rotation().w(), 0);
  EXPECT_NEAR(r.w() * d.w() + r.x() * d.x() + r.y() * d.y() + r.z() * d.z(), 0, kTol);
  v1::LookupResponse X_AW;
  EXPECT_GRPC_OK(Lookup("arm", "world", &X_AW));
  // The inverse: R^T, -R^T t = -(Rz-90 (2,2,3)) = -(2,-2,3).
  EXPECT_NEAR(X_AW.transform().translation().x(), -2, kTol);
  EXPECT_NEAR(X_AW.transform().translation().y(), 2, kTol);
  EXPECT_NEAR(X_AW.transform().translation().z(), -3, kTol);
}

TEST_F(FrameTreeServiceTest, LookupErrors) {
  PutSmallTree();
  v1::LookupResponse response;
  grpc::Status status = Lookup("world", "nowhere", &response);
  EXPECT_GRPC_ERROR(status, StatusCode::NOT_FOUND, "nowhere");
  EXPECT_EQ(DetailOf(status).frame(), "nowhere");
  EXPECT_GRPC_ERROR(Lookup("moon", "arm", &response), StatusCode::FAILED_PRECONDITION, "moon");
  EXPECT_GRPC_ERROR(Lookup("", "arm", &response), StatusCode::INVALID_ARGUMENT, "target_frame");
  v1::LookupRequest request;
  request.set_target_frame("world");
  request.set_source_frame("arm");
  request.set_mode(v1::TIME_MODE_AT);
  grpc::ClientContext c1;
  EXPECT_GRPC_ERROR(stub_->Lookup(&c1, request, &response), StatusCode::INVALID_ARGUMENT,
                    "required with TIME_MODE_AT");
  request.set_mode(static_cast<v1::TimeMode>(9));
  grpc::ClientContext c2;
  EXPECT_GRPC_ERROR(stub_->Lookup(&c2, request, &response), StatusCode::INVALID_ARGUMENT,
                    "unknown TimeMode");
  request.set_mode(v1::TIME_MODE_LATEST);
  request.set_interpolation(static_cast<v1::Interpolation>(5));
  grpc::ClientContext c3;
  EXPECT_GRPC_ERROR(stub_->Lookup(&c3, request, &response), StatusCode::INVALID_ARGUMENT,
                    "unknown Interpolation");
}

TEST_F(FrameTreeServiceTest, DynamicFrameInterpolatesAndReportsRange) {
  PutSmallTree();
  const int64_t t0 = 1'700'000'000'123'456'789;
  v1::PutFramesRequest request;
  *request.add_operations() = Dynamic("robot", "world", t0, Translation(0, 0, 0));
  v1::Sample* s = request.mutable_operations(0)->mutable_upsert()->add_samples();
  *s->mutable_stamp() = Stamp(t0 + 1'000'000'000);
  *s->mutable_pose() = Translation(2, 0, 0);
  EXPECT_GRPC_OK(Put(request));
  v1::LookupResponse mid;
  EXPECT_GRPC_OK(Lookup("world", "robot", &mid, v1::TIME_MODE_AT, t0 + 250'000'000));
  EXPECT_NEAR(mid.transform().translation().x(), 0.5, kTol);
  EXPECT_EQ(mid.time_used().seconds(), (t0 + 250'000'000) / 1'000'000'000);
  EXPECT_EQ(mid.time_used().nanos(), (t0 + 250'000'000) % 1'000'000'000);
  v1::LookupResponse latest;
  EXPECT_GRPC_OK(Lookup("world", "robot", &latest));
  EXPECT_NEAR(latest.transform().translation().x(), 2, kTol);
  v1::LookupResponse out;
  grpc::Status status = Lookup("world", "robot", &out, v1::TIME_MODE_AT, t0 + 1'000'000'001);
  EXPECT_GRPC_ERROR(status, StatusCode::OUT_OF_RANGE, "robot");
  v1::ErrorDetail detail = DetailOf(status);
  EXPECT_EQ(detail.edge(), "robot");
  EXPECT_EQ(detail.available_from().seconds(), t0 / 1'000'000'000);
  EXPECT_EQ(detail.available_from().nanos(), t0 % 1'000'000'000);
  EXPECT_EQ(detail.available_until().nanos(), (t0 + 1'000'000'000) % 1'000'000'000);
  EXPECT_EQ(detail.requested_time().nanos(), (t0 + 1'000'000'001) % 1'000'000'000);
}

TEST_F(FrameTreeServiceTest, AtRevisionReadsOldSnapshotsUntilCompacted) {
  server::ServerOptions options;
  options.tree.retained_revisions = 2;
  StartServer(options);
  PutSmallTree();                                                      // revision 1
  EXPECT_GRPC_OK(Put(Static("base", "world", Translation(5, 0, 0))));  // 2
  EXPECT_GRPC_OK(Put(Static("base", "world", Translation(9, 0, 0))));  // 3
  v1::LookupRequest request;
  request.set_target_frame("world");
  request.set_source_frame("base");
  request.set_at_revision(2);
  v1::LookupResponse response;
  {
    grpc::ClientContext context;
    EXPECT_GRPC_OK(stub_->Lookup(&context, request, &response));
  }
  EXPECT_EQ(response.revision(), 2);
  EXPECT_NEAR(response.transform().translation().x(), 5, kTol);
  request.set_at_revision(1);
  grpc::ClientContext context;
  EXPECT_GRPC_ERROR(stub_->Lookup(&context, request, &response), StatusCode::OUT_OF_RANGE,
                    "at_revision: revision 1 was compacted");
}

TEST_F(FrameTreeServiceTest, ListAndGetFrames) {
  PutSmallTree();
  v1::ListFramesResponse list;
  {
    grpc::ClientContext context;
    EXPECT_GRPC_OK(stub_->ListFrames(&context, {}, &list));
  }
  ASSERT_EQ(list.frames_size(), 4);
  EXPECT_EQ(list.revision(), 1);
  // Parents before children.
  std::map<std::string, int> position;
  for (int i = 0; i < list.frames_size(); ++i) position[list.frames(i).name()] = i;
  EXPECT_LT(position["world"], position["base"]);
  EXPECT_LT(position["base"], position["arm"]);
  v1::ListFramesRequest subtree;
  subtree.set_root("base");
  {
    grpc::ClientContext context;
    EXPECT_GRPC_OK(stub_->ListFrames(&context, subtree, &list));
  }
  EXPECT_EQ(list.frames_size(), 2);
  v1::GetFrameRequest get;
  get.set_name("arm");
  v1::GetFrameResponse frame;
  {
    grpc::ClientContext context;
    EXPECT_GRPC_OK(stub_->GetFrame(&context, get, &frame));
  }
  EXPECT_EQ(frame.frame().parent(), "base");
  EXPECT_EQ(frame.frame().kind(), v1::FRAME_KIND_STATIC);
  EXPECT_EQ(frame.frame().authority(), "test");
  EXPECT_EQ(frame.frame().depth(), 2);
  EXPECT_NEAR(frame.frame().pose().translation().x(), 1, kTol);
  get.set_name("bad name");
  grpc::ClientContext context;
  EXPECT_GRPC_ERROR(stub_->GetFrame(&context, get, &frame), StatusCode::INVALID_ARGUMENT, "name");
}

TEST_F(FrameTreeServiceTest, LookupBatchAnswersEachAgainstOneSnapshot) {
  PutSmallTree();
  v1::LookupBatchRequest request;
  for (const char* source : {"arm", "nowhere", "base"}) {
    v1::LookupRequest* lookup = request.add_lookups();
    lookup->set_target_frame("world");
    lookup->set_source_frame(source);
  }
  v1::LookupBatchResponse response;
  grpc::ClientContext context;
  EXPECT_GRPC_OK(stub_->LookupBatch(&context, request, &response));
  ASSERT_EQ(response.results_size(), 3);
  EXPECT_EQ(response.revision(), 1);
  EXPECT_TRUE(response.results(0).has_response());
  EXPECT_NEAR(response.results(0).response().transform().translation().x(), 2, kTol);
  ASSERT_TRUE(response.results(1).has_error());
  EXPECT_EQ(response.results(1).error().code(), static_cast<int>(StatusCode::NOT_FOUND));
  EXPECT_EQ(response.results(1).error().frame(), "nowhere");
  EXPECT_NEAR(response.results(2).response().transform().translation().z(), 3, kTol);
}

TEST_F(FrameTreeServiceTest, ComposeMultipliesLeftToRight) {
  PutSmallTree();
  v1::ComposeRequest request;
  // X_WA · X_AW⁻¹... : terms [lookup X_WB, inline X_BA] must equal lookup X_WA.
  v1::ComposeTerm* t1 = request.add_terms();
  t1->mutable_lookup()->set_target_frame("world");
  t1->mutable_lookup()->set_source_frame("base");
  *request.add_terms()->mutable_transform() = Pose(std::sqrt(0.5), 0, 0, std::sqrt(0.5), 1, 0, 0);
  v1::ComposeResponse response;
  {
    grpc::ClientContext context;
    EXPECT_GRPC_OK(stub_->Compose(&context, request, &response));
  }
  EXPECT_NEAR(response.transform().translation().x(), 2, kTol);
  EXPECT_NEAR(response.transform().translation().y(), 2, kTol);
  // Inverting the second term of X_WB · X_BA⁻¹ ... then composing with X_BA gives X_WB back.
  request.mutable_terms(1)->set_invert(true);
  *request.add_terms()->mutable_transform() = Pose(std::sqrt(0.5), 0, 0, std::sqrt(0.5), 1, 0, 0);
  {
    grpc::ClientContext context;
    EXPECT_GRPC_OK(stub_->Compose(&context, request, &response));
  }
  EXPECT_NEAR(response.transform().translation().x(), 1, kTol);
  EXPECT_NEAR(response.transform().translation().y(), 2, kTol);
  EXPECT_NEAR(std::abs(response.transform().rotation().w()), 1, kTol);
  grpc::ClientContext context;
  EXPECT_GRPC_ERROR(stub_->Compose(&context, v1::ComposeRequest{}, &response),
                    StatusCode::INVALID_ARGUMENT, "terms");
}

TEST_F(FrameTreeServiceTest, ApplyTransformsPointsVectorsAndPoses) {
  PutSmallTree();
  v1::ApplyRequest request;
  request.mutable_transform()->mutable_lookup()->set_target_frame("world");
  request.mutable_transform()->mutable_lookup()->set_source_frame("arm");
  for (double v : {1.0, 0.0, 0.0, 0.0, 1.0, 0.0}) request.add_points(v);
  for (double v : {1.0, 0.0, 0.0}) request.add_vectors(v);
  *request.add_poses() = Translation(1, 0, 0);
  v1::ApplyResponse response;
  {
    grpc::ClientContext context;
    EXPECT_GRPC_OK(stub_->Apply(&context, request, &response));
  }
  ASSERT_EQ(response.points_size(), 6);
  // p_W = X_WA p_A with X_WA = (Rz90, (2,2,3)).
  EXPECT_NEAR(response.points(0), 2, kTol);
  EXPECT_NEAR(response.points(1), 3, kTol);
  EXPECT_NEAR(response.points(2), 3, kTol);
  EXPECT_NEAR(response.points(3), 1, kTol);
  EXPECT_NEAR(response.points(4), 2, kTol);
  ASSERT_EQ(response.vectors_size(), 3);
  EXPECT_NEAR(response.vectors(0), 0, kTol);
  EXPECT_NEAR(response.vectors(1), 1, kTol);
  ASSERT_EQ(response.poses_size(), 1);
  EXPECT_NEAR(response.poses(0).translation().y(), 3, kTol);
  request.add_points(1.0);
  grpc::ClientContext context;
  EXPECT_GRPC_ERROR(stub_->Apply(&context, request, &response), StatusCode::INVALID_ARGUMENT,
                    "triples");
}

TEST_F(FrameTreeServiceTest, GetStatsCountsCallsAndErrors) {
  PutSmallTree();
  v1::LookupResponse response;
  EXPECT_FALSE(Lookup("world", "nowhere", &response).ok());
  v1::GetStatsResponse stats;
  grpc::ClientContext context;
  EXPECT_GRPC_OK(stub_->GetStats(&context, {}, &stats));
  EXPECT_EQ(stats.frames(), 4);
  EXPECT_EQ(stats.samples(), 4);
  EXPECT_EQ(stats.revision(), 1);
  std::map<std::string, std::pair<int64_t, int64_t>> by_method;
  for (const auto& m : stats.methods()) by_method[m.method()] = {m.calls(), m.errors()};
  EXPECT_EQ(by_method["PutFrames"], std::make_pair(int64_t{1}, int64_t{0}));
  EXPECT_EQ(by_method["Lookup"], std::make_pair(int64_t{1}, int64_t{1}));
}

// ------------------------------------------------------------------------------- concurrency

// A writer moves two frames together in every batch (a and b stay 1 m apart along x, whatever
// their common offset); readers must never see them from different revisions.
TEST_F(FrameTreeServiceTest, ConcurrentReadersNeverSeeHalfAppliedBatches) {
  v1::PutFramesRequest init;
  *init.add_operations() = Root("world");
  *init.add_operations() = Static("a", "world", Translation(0, 0, 0));
  *init.add_operations() = Static("b", "world", Translation(1, 0, 0));
  EXPECT_GRPC_OK(Put(init));
  std::atomic<bool> stop{false};
  std::thread writer([&] {
    for (int i = 1; i <= 300; ++i) {
      v1::PutFramesRequest request;
      *request.add_operations() = Static("a", "world", Translation(i, i, 0));
      *request.add_operations() = Static("b", "world", Translation(i + 1, i, 0));
      EXPECT_GRPC_OK(Put(request));
    }
    stop = true;
  });
  std::vector<std::thread> readers;
  std::atomic<int> reads{0};
  for (int r = 0; r < 4; ++r) {
    readers.emplace_back([&] {
      while (!stop) {
        v1::LookupBatchRequest request;
        for (const char* source : {"a", "b"}) {
          v1::LookupRequest* lookup = request.add_lookups();
          lookup->set_target_frame("world");
          lookup->set_source_frame(source);
        }
        v1::LookupBatchResponse response;
        grpc::ClientContext context;
        ASSERT_TRUE(stub_->LookupBatch(&context, request, &response).ok());
        const auto& ta = response.results(0).response().transform().translation();
        const auto& tb = response.results(1).response().transform().translation();
        EXPECT_EQ(response.results(0).response().revision(), response.revision());
        EXPECT_NEAR(tb.x() - ta.x(), 1, kTol);
        EXPECT_NEAR(tb.y() - ta.y(), 0, kTol);
        ++reads;
      }
    });
  }
  writer.join();
  for (std::thread& t : readers) t.join();
  EXPECT_GT(reads.load(), 0);
}

}  // namespace
}  // namespace frametree::testing
