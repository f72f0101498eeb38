#include "server/server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>

#include <algorithm>
#include <chrono>
#include <cstdint>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "server/log.h"
#include "store/etcd_store.h"

namespace frametree::server {

absl::Status ValidateListenAddress(absl::string_view address) {
  if (absl::StartsWith(address, "unix:")) {
    if (address.size() == 5) {
      return absl::InvalidArgumentError(
          "--listen: 'unix:' needs a socket path, e.g. unix:/tmp/ft.sock");
    }
    return absl::OkStatus();
  }
  const size_t colon = address.rfind(':');
  if (colon == absl::string_view::npos || colon == 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--listen: '", address, "' is not host:port or unix:PATH (e.g. 127.0.0.1:50051)"));
  }
  absl::string_view host = address.substr(0, colon);
  if (absl::StartsWith(host, "[") != absl::EndsWith(host, "]")) {
    return absl::InvalidArgumentError(
        absl::StrCat("--listen: '", address, "' has an unbalanced IPv6 bracket"));
  }
  uint32_t port = 0;
  if (!absl::SimpleAtoi(address.substr(colon + 1), &port) || port > 65535) {
    return absl::InvalidArgumentError(
        absl::StrCat("--listen: '", address, "' has no valid port (0-65535)"));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<Server>> Server::Start(const ServerOptions& options) {
  if (absl::Status s = ValidateListenAddress(options.listen_address); !s.ok()) return s;

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();

  absl::StatusOr<std::unique_ptr<store::Store>> store = store::OpenAnyStore(options.store);
  if (!store.ok()) return store.status();
  absl::StatusOr<std::unique_ptr<FrameTreeService>> service =
      FrameTreeService::Create(options.tree, options.service, *std::move(store));
  if (!service.ok()) return service.status();
  std::unique_ptr<Server> server(new Server());
  server->service_ = *std::move(service);
  grpc::ServerBuilder builder;
  builder.RegisterService(server->service_.get());
  // gRPC turns SO_REUSEPORT on by default: a second server on the same port would bind
  // silently and take half the connections. Refuse instead.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS,
                             static_cast<int>(absl::ToInt64Milliseconds(options.keepalive_time)));
  builder.AddChannelArgument(
      GRPC_ARG_KEEPALIVE_TIMEOUT_MS,
      static_cast<int>(absl::ToInt64Milliseconds(options.keepalive_timeout)));
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 10000);
  builder.SetMaxReceiveMessageSize(options.max_receive_message_bytes);
  builder.AddListeningPort(options.listen_address, grpc::InsecureServerCredentials(),
                           &server->port_);
  server->server_ = builder.BuildAndStart();
  if (server->server_ == nullptr) {
    return absl::UnavailableError(absl::StrCat("cannot listen on '", options.listen_address,
                                               "' (address in use, not local, or not permitted)"));
  }
  if (absl::StartsWith(options.listen_address, "unix:")) server->port_ = 0;
  auto* replicated = dynamic_cast<const store::ReplicatedStore*>(&server->service_->store());
  if (replicated == nullptr) {
    server->server_->GetHealthCheckService()->SetServingStatus(true);
    return server;
  }
  // A replica serves (health SERVING) only while it follows the change stream and has caught up.
  server->server_->GetHealthCheckService()->SetServingStatus(false);
  Server* s = server.get();
  s->health_thread_ = std::thread([s, replicated] {
    bool serving = false;
    while (!s->stop_health_.WaitForNotificationWithTimeout(absl::Milliseconds(50))) {
      const bool now = replicated->caught_up();
      if (now != serving) {
        serving = now;
        s->server_->GetHealthCheckService()->SetServingStatus(serving);
      }
    }
  });
  return server;
}

void Server::Shutdown(absl::Duration grace) {
  if (shut_down_ || server_ == nullptr) return;
  shut_down_ = true;
  stop_health_.Notify();
  if (health_thread_.joinable()) health_thread_.join();
  server_->GetHealthCheckService()->SetServingStatus(false);
  service_->BeginShutdown(absl::Now() + std::min(grace, absl::Seconds(1)));
  server_->Shutdown(std::chrono::system_clock::now() +
                    std::chrono::microseconds(absl::ToInt64Microseconds(grace)));
  service_->FlushWrites();
}

void Server::Wait() {
  if (server_ != nullptr) server_->Wait();
}

Server::~Server() {
  Shutdown(absl::ZeroDuration());
  Wait();
}

}  // namespace frametree::server
