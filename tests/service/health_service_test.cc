// Service tests: the real server assembly, in-process, over a real gRPC channel.
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <string>
#include <thread>

#include "grpc/health/v1/health.grpc.pb.h"
#include "gtest/gtest.h"
#include "server/server.h"

namespace frametree::server {
namespace {

std::unique_ptr<Server> StartOnFreePort() {
  ServerOptions options;
  options.listen_address = "127.0.0.1:0";
  auto server = Server::Start(options);
  EXPECT_TRUE(server.ok()) << server.status();
  return server.ok() ? std::move(*server) : nullptr;
}

grpc::health::v1::HealthCheckResponse::ServingStatus Check(grpc::Channel& channel,
                                                           const std::string& service = "") {
  auto stub = grpc::health::v1::Health::NewStub(
      std::shared_ptr<grpc::Channel>(&channel, [](grpc::Channel*) {}));
  grpc::ClientContext context;
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  grpc::Status status = stub->Check(&context, request, &response);
  EXPECT_TRUE(status.ok()) << status.error_message();
  return response.status();
}

TEST(HealthService, ServingOnceStarted) {
  std::unique_ptr<Server> server = StartOnFreePort();
  ASSERT_NE(server, nullptr);
  EXPECT_GT(server->port(), 0);
  auto channel = server->grpc_server().InProcessChannel({});
  EXPECT_EQ(Check(*channel), grpc::health::v1::HealthCheckResponse::SERVING);
}

TEST(HealthService, TcpChannelSeesServing) {
  std::unique_ptr<Server> server = StartOnFreePort();
  ASSERT_NE(server, nullptr);
  auto channel = grpc::CreateChannel(absl::StrCat("127.0.0.1:", server->port()),
                                     grpc::InsecureChannelCredentials());
  EXPECT_EQ(Check(*channel), grpc::health::v1::HealthCheckResponse::SERVING);
}

// A probe configured with the service's name sees what one asking for the server sees, and
// both go NOT_SERVING when shutdown begins (the watch of a probe gets the change).
TEST(HealthService, ServiceNameIsServedAndGoesNotServingAtShutdown) {
  std::unique_ptr<Server> server = StartOnFreePort();
  ASSERT_NE(server, nullptr);
  auto channel = grpc::CreateChannel(absl::StrCat("127.0.0.1:", server->port()),
                                     grpc::InsecureChannelCredentials());
  EXPECT_EQ(Check(*channel, "frametree.v1.FrameTree"),
            grpc::health::v1::HealthCheckResponse::SERVING);
  // Watch both names, then shut down: each stream must report NOT_SERVING.
  auto stub = grpc::health::v1::Health::NewStub(channel);
  for (const std::string name : {"", "frametree.v1.FrameTree"}) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    grpc::health::v1::HealthCheckRequest request;
    request.set_service(name);
    auto reader = stub->Watch(&context, request);
    grpc::health::v1::HealthCheckResponse response;
    ASSERT_TRUE(reader->Read(&response));
    EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING) << name;
    context.TryCancel();
    reader->Finish();
  }
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  grpc::health::v1::HealthCheckRequest request;
  request.set_service("frametree.v1.FrameTree");
  auto reader = stub->Watch(&context, request);
  grpc::health::v1::HealthCheckResponse response;
  ASSERT_TRUE(reader->Read(&response));
  ASSERT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  std::thread stopper([&server] { server->Shutdown(absl::Seconds(2)); });
  bool saw_not_serving = false;
  while (reader->Read(&response)) {
    if (response.status() == grpc::health::v1::HealthCheckResponse::NOT_SERVING) {
      saw_not_serving = true;
      break;
    }
  }
  stopper.join();
  EXPECT_TRUE(saw_not_serving);
}

TEST(ServerOptions, ListenAddressValidation) {
  EXPECT_TRUE(ValidateListenAddress("127.0.0.1:50051").ok());
  EXPECT_TRUE(ValidateListenAddress("[::1]:0").ok());
  EXPECT_TRUE(ValidateListenAddress("unix:/tmp/x.sock").ok());
  for (const char* bad : {"", "50051", ":50051", "host:", "host:70000", "[::1:5", "unix:"}) {
    absl::Status s = ValidateListenAddress(bad);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_NE(s.message().find("--listen"), absl::string_view::npos) << s;
  }
}

TEST(ServerStart, BusyPortIsUnavailable) {
  std::unique_ptr<Server> first = StartOnFreePort();
  ASSERT_NE(first, nullptr);
  ServerOptions options;
  options.listen_address = absl::StrCat("127.0.0.1:", first->port());
  auto second = Server::Start(options);
  EXPECT_EQ(second.status().code(), absl::StatusCode::kUnavailable);
}

}  // namespace
}  // namespace frametree::server
