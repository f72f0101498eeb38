// Helpers for service tests: a real server in-process, a stub over its in-process channel,
// request builders and status assertions that print the server's message.
#ifndef FRAMETREE_TESTS_SERVICE_SERVICE_TEST_UTIL_H_
#define FRAMETREE_TESTS_SERVICE_SERVICE_TEST_UTIL_H_

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "frametree/v1/frametree.grpc.pb.h"
#include "google/rpc/status.pb.h"
#include "gtest/gtest.h"
#include "server/server.h"

namespace frametree::testing {

namespace v1 = ::frametree::v1;

// A server on a free loopback port whose clock the test sets (ns since the epoch).
class ServiceFixture : public ::testing::Test {
 protected:
  void SetUp() override { StartServer(server::ServerOptions{}); }

  void StartServer(server::ServerOptions options) {
    server_.reset();
    options.listen_address = "127.0.0.1:0";
    options.tree.clock = [this] { return now_ns_.load(); };
    options.service.ttl_sweep_interval = ttl_sweep_interval_;
    auto server = server::Server::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
    stub_ = v1::FrameTree::NewStub(server_->grpc_server().InProcessChannel({}));
  }

  // Commits the batch; returns its revision (0 on error, which fails the test).
  int64_t Put(const v1::PutFramesRequest& request) {
    v1::PutFramesResponse response;
    grpc::ClientContext context;
    const grpc::Status status = stub_->PutFrames(&context, request, &response);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return status.ok() ? response.revision() : 0;
  }

  std::unique_ptr<server::Server> server_;
  std::unique_ptr<v1::FrameTree::Stub> stub_;
  std::atomic<int64_t> now_ns_{1'700'000'000'000'000'000};
  // Tests sweep by hand (FrameTree::ExpireStale) unless they set an interval before starting.
  absl::Duration ttl_sweep_interval_ = absl::ZeroDuration();
};

inline v1::TransformInput Pose(double w, double x, double y, double z, double tx, double ty,
                               double tz) {
  v1::TransformInput in;
  auto* rt = in.mutable_rotation_translation();
  rt->mutable_rotation()->set_w(w);
  rt->mutable_rotation()->set_x(x);
  rt->mutable_rotation()->set_y(y);
  rt->mutable_rotation()->set_z(z);
  rt->mutable_translation()->set_x(tx);
  rt->mutable_translation()->set_y(ty);
  rt->mutable_translation()->set_z(tz);
  return in;
}
inline v1::TransformInput Translation(double x, double y, double z) {
  return Pose(1, 0, 0, 0, x, y, z);
}

inline google::protobuf::Timestamp Stamp(int64_t ns) {
  google::protobuf::Timestamp t;
  t.set_seconds(ns / 1'000'000'000);
  t.set_nanos(static_cast<int32_t>(ns % 1'000'000'000));
  return t;
}

inline v1::FrameOperation Static(const std::string& name, const std::string& parent,
                                 const v1::TransformInput& pose) {
  v1::FrameOperation op;
  op.mutable_upsert()->set_name(name);
  op.mutable_upsert()->set_parent(parent);
  op.mutable_upsert()->set_kind(v1::FRAME_KIND_STATIC);
  *op.mutable_upsert()->mutable_pose() = pose;
  return op;
}
inline v1::FrameOperation Root(const std::string& name) {
  v1::FrameOperation op;
  op.mutable_upsert()->set_name(name);
  return op;
}
inline v1::FrameOperation Dynamic(const std::string& name, const std::string& parent,
                                  int64_t stamp_ns, const v1::TransformInput& pose) {
  v1::FrameOperation op;
  op.mutable_upsert()->set_name(name);
  op.mutable_upsert()->set_parent(parent);
  op.mutable_upsert()->set_kind(v1::FRAME_KIND_DYNAMIC);
  v1::Sample* sample = op.mutable_upsert()->add_samples();
  *sample->mutable_stamp() = Stamp(stamp_ns);
  *sample->mutable_pose() = pose;
  return op;
}

// The ErrorDetail the server put into the google.rpc.Status trailer.
inline v1::ErrorDetail DetailOf(const grpc::Status& status) {
  google::rpc::Status rpc_status;
  v1::ErrorDetail detail;
  EXPECT_TRUE(rpc_status.ParseFromString(status.error_details())) << "no google.rpc.Status";
  EXPECT_EQ(rpc_status.code(), static_cast<int>(status.error_code()));
  EXPECT_EQ(rpc_status.details_size(), 1);
  if (rpc_status.details_size() == 1) {
    EXPECT_TRUE(rpc_status.details(0).UnpackTo(&detail));
  }
  return detail;
}

// A ServiceFixture that also reaches its server over TCP with gRPC's default channel options
// (4 MiB a message, as every stock client has), and builds big trees.
class TcpServiceFixture : public ServiceFixture {
 protected:
  void SetUp() override { StartTcp(server::ServerOptions{}); }
  void StartTcp(server::ServerOptions options) {
    StartServer(options);
    tcp_ = v1::FrameTree::NewStub(grpc::CreateChannel(absl::StrCat("127.0.0.1:", server_->port()),
                                                      grpc::InsecureChannelCredentials()));
  }

  using ServiceFixture::Put;
  int64_t Put(const v1::FrameOperation& op) {
    v1::PutFramesRequest request;
    *request.add_operations() = op;
    return Put(request);
  }
  // world, then `groups` frames "g<i>" under it, each with `leaves` leaves "g<i>/<pad>l<j>"
  // (`pad`: long names), in batches of about 9,000 operations. Returns the last revision.
  int64_t PutTree(int groups, int leaves, const std::string& pad = "") {
    v1::PutFramesRequest request;
    *request.add_operations() = Root("world");
    int64_t revision = 0;
    for (int g = 0; g < groups; ++g) {
      *request.add_operations() = Static(absl::StrCat("g", g), "world", Translation(g, 0, 0));
      for (int l = 0; l < leaves; ++l) {
        *request.add_operations() = Static(absl::StrCat("g", g, "/", pad, "l", l),
                                           absl::StrCat("g", g), Translation(0, l, 0));
      }
      if (request.operations_size() > 9'000) {
        revision = Put(request);
        request.Clear();
      }
    }
    if (request.operations_size() > 0) revision = Put(request);
    return revision;
  }

  std::unique_ptr<v1::FrameTree::Stub> tcp_;
};

}  // namespace frametree::testing

// Checks a grpc::Status's code and that its message contains `substring`.
#define EXPECT_GRPC_ERROR(status_expr, code, substring)                                       \
  do {                                                                                        \
    const ::grpc::Status frametree_s_ = (status_expr);                                        \
    EXPECT_EQ(frametree_s_.error_code(), (code)) << frametree_s_.error_message();             \
    EXPECT_NE(frametree_s_.error_message().find(substring), std::string::npos)                \
        << "message: '" << frametree_s_.error_message() << "' lacks '" << (substring) << "'"; \
  } while (false)

#define EXPECT_GRPC_OK(status_expr)                                           \
  do {                                                                        \
    const ::grpc::Status frametree_s_ = (status_expr);                        \
    EXPECT_TRUE(frametree_s_.ok())                                            \
        << frametree_s_.error_code() << ": " << frametree_s_.error_message(); \
  } while (false)

#define ASSERT_GRPC_OK(status_expr)                                           \
  do {                                                                        \
    const ::grpc::Status frametree_s_ = (status_expr);                        \
    ASSERT_TRUE(frametree_s_.ok())                                            \
        << frametree_s_.error_code() << ": " << frametree_s_.error_message(); \
  } while (false)

#endif  // FRAMETREE_TESTS_SERVICE_SERVICE_TEST_UTIL_H_
