// Service tests: an upsert that leaves a field unset keeps its stored value; a root is asked
// for explicitly (parent set to ""). Over a TCP channel to the real server.
#include <grpcpp/grpcpp.h>

#include <string>

#include "absl/strings/str_cat.h"
#include "client/client.h"
#include "service_test_util.h"

namespace frametree::testing {
namespace {

using grpc::StatusCode;

class PresenceTest : public ServiceFixture {
 protected:
  void SetUp() override {
    server::ServerOptions options;
    options.tree.default_history.window_ns = 30'000'000'000;  // not the built-in 10 s
    StartServer(options);
    tcp_ = v1::FrameTree::NewStub(grpc::CreateChannel(absl::StrCat("127.0.0.1:", server_->port()),
                                                      grpc::InsecureChannelCredentials()));
    // world, other (roots); world ─ arm (dynamic, 2 samples); world ─ cam (static)
    v1::PutFramesRequest put;
    *put.add_operations() = Root("world");
    *put.add_operations() = Root("other");
    *put.add_operations() = Dynamic("arm", "world", now_ns_ - 2, Translation(1, 0, 0));
    *put.add_operations() = Dynamic("arm2", "world", now_ns_ - 2, Translation(1, 0, 0));
    *put.add_operations() = Static("cam", "world", Pose(0, 1, 0, 0, 1, 2, 3));
    ASSERT_TRUE(Put(put).ok());
    v1::PutFramesRequest second;
    *second.add_operations() = Dynamic("arm", "world", now_ns_ - 1, Translation(2, 0, 0));
    ASSERT_TRUE(Put(second).ok());
  }

  grpc::Status Put(const v1::PutFramesRequest& request) {
    grpc::ClientContext context;
    v1::PutFramesResponse response;
    return tcp_->PutFrames(&context, request, &response);
  }
  grpc::Status Put(const v1::FrameOperation& op) {
    v1::PutFramesRequest request;
    *request.add_operations() = op;
    return Put(request);
  }
  v1::Frame Get(const std::string& name) {
    grpc::ClientContext context;
    v1::GetFrameRequest request;
    request.set_name(name);
    v1::GetFrameResponse response;
    EXPECT_TRUE(tcp_->GetFrame(&context, request, &response).ok()) << name;
    return response.frame();
  }

  std::unique_ptr<v1::FrameTree::Stub> tcp_;
};

// An update without `parent` (what a client built before `optional` sent for ""): the parent
// and the history stay (before: the frame became a root and lost its samples).
TEST_F(PresenceTest, UnsetParentKeepsParentAndHistory) {
  v1::FrameOperation op = Dynamic("arm", "", now_ns_, Translation(3, 0, 0));
  op.mutable_upsert()->clear_parent();
  op.mutable_upsert()->clear_kind();
  ASSERT_FALSE(op.upsert().has_parent());
  EXPECT_GRPC_OK(Put(op));
  const v1::Frame arm = Get("arm");
  EXPECT_EQ(arm.parent(), "world");
  EXPECT_EQ(arm.kind(), v1::FRAME_KIND_DYNAMIC);
  EXPECT_EQ(arm.sample_count(), 3);
  // Only settings: kind and parent both kept.
  v1::FrameOperation ttl;
  ttl.mutable_upsert()->set_name("arm");
  ttl.mutable_upsert()->mutable_time_to_live()->set_seconds(60);
  EXPECT_GRPC_OK(Put(ttl));
  EXPECT_EQ(Get("arm").parent(), "world");
  EXPECT_EQ(Get("arm").sample_count(), 3);
  EXPECT_EQ(Get("arm").time_to_live().seconds(), 60);
}

TEST_F(PresenceTest, ExplicitEmptyParentMakesARoot) {
  v1::FrameOperation op;
  op.mutable_upsert()->set_name("cam");
  op.mutable_upsert()->set_parent("");
  ASSERT_TRUE(op.upsert().has_parent());
  EXPECT_GRPC_OK(Put(op));
  EXPECT_EQ(Get("cam").parent(), "");
  EXPECT_EQ(Get("cam").depth(), 0);
}

// Re-parenting a static frame without its pose keeps the pose (before: INVALID_ARGUMENT, the
// pose had to be sent again).
TEST_F(PresenceTest, ReparentingAStaticFrameKeepsItsPose) {
  const v1::Frame before = Get("cam");
  v1::FrameOperation op;
  op.mutable_upsert()->set_name("cam");
  op.mutable_upsert()->set_parent("other");
  EXPECT_GRPC_OK(Put(op));
  const v1::Frame after = Get("cam");
  EXPECT_EQ(after.parent(), "other");
  EXPECT_EQ(after.kind(), v1::FRAME_KIND_STATIC);
  EXPECT_EQ(after.pose().translation().z(), before.pose().translation().z());
  EXPECT_EQ(after.pose().translation().x(), 1);
  EXPECT_EQ(after.pose().rotation().x(), 1);
  // A new static child without a pose is still refused, naming the field.
  v1::FrameOperation child;
  child.mutable_upsert()->set_name("lens");
  child.mutable_upsert()->set_parent("cam");
  child.mutable_upsert()->set_kind(v1::FRAME_KIND_STATIC);
  const grpc::Status refused = Put(child);
  EXPECT_GRPC_ERROR(refused, StatusCode::INVALID_ARGUMENT, "operations[0].upsert.pose");
  EXPECT_EQ(DetailOf(refused).field(), "operations[0].upsert.pose");
  EXPECT_EQ(DetailOf(refused).frame(), "lens");
}

// Setting one history limit keeps the other (before: the unset one reverted to the built-in
// default, not even the server's --history_window).
TEST_F(PresenceTest, OneHistoryLimitKeepsTheOther) {
  v1::FrameOperation op;
  op.mutable_upsert()->set_name("arm2");
  op.mutable_upsert()->set_max_samples(7);
  EXPECT_GRPC_OK(Put(op));
  EXPECT_EQ(Get("arm2").max_samples(), 7);
  EXPECT_EQ(Get("arm2").history_window().seconds(), 30);
  v1::FrameOperation zero;
  zero.mutable_upsert()->set_name("arm2");
  zero.mutable_upsert()->set_max_samples(0);
  const grpc::Status refused = Put(zero);
  EXPECT_EQ(refused.error_code(), StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(DetailOf(refused).field(), "operations[0].upsert.max_samples");
}

// The C++ client library keeps its documented meaning: parent "" is a root.
TEST_F(PresenceTest, ClientLibraryPutStaticWithEmptyParentMakesARoot) {
  std::unique_ptr<Client> c = Client::FromChannel(grpc::CreateChannel(
      absl::StrCat("127.0.0.1:", server_->port()), grpc::InsecureChannelCredentials()));
  ASSERT_TRUE(c->PutStatic("cam", "", RigidTransform::Identity()).ok());
  EXPECT_EQ(Get("cam").parent(), "");
  ASSERT_TRUE(c->PutStatic("cam", "other", RigidTransform::Identity()).ok());
  EXPECT_EQ(Get("cam").parent(), "other");
}

}  // namespace
}  // namespace frametree::testing
