#include "server/server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/impl/server_builder_option.h>
#include <grpcpp/resource_quota.h>
#include <grpcpp/security/server_credentials.h>
#include <openssl/pem.h>
#include <openssl/x509.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <fstream>
#include <sstream>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "frametree/core/status_macros.h"
#include "server/log.h"
#include "server/request_parse_errors.h"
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

bool IsLocalAddress(absl::string_view address) {
  if (absl::StartsWith(address, "unix:") || absl::StartsWith(address, "unix-abstract:")) {
    return true;
  }
  const size_t colon = address.rfind(':');
  absl::string_view host = colon == absl::string_view::npos ? address : address.substr(0, colon);
  return absl::StartsWith(host, "127.") || host == "[::1]" || host == "localhost";
}

namespace {

// The longest drain at shutdown (a quarter of the grace when that is shorter).
constexpr absl::Duration kShutdownDrain = absl::Milliseconds(500);

// Removes gRPC's reflection plugin from one builder (it is registered for every builder).
class WithoutReflection final : public grpc::ServerBuilderOption {
 public:
  void UpdateArguments(grpc::ChannelArguments* /*args*/) override {}
  void UpdatePlugins(std::vector<std::unique_ptr<grpc::ServerBuilderPlugin>>* plugins) override {
    plugins->erase(std::remove_if(plugins->begin(), plugins->end(),
                                  [](const std::unique_ptr<grpc::ServerBuilderPlugin>& plugin) {
                                    return plugin->name() == "proto_server_reflection";
                                  }),
                   plugins->end());
  }
};

absl::StatusOr<std::string> ReadPem(const std::string& path, absl::string_view flag) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::FailedPreconditionError(absl::StrCat(flag, ": cannot read '", path, "'"));
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// Checks the PEM files with OpenSSL so that a bad file is named at start (gRPC only says that
// the port could not be added).
absl::Status CheckTlsFiles(const TlsOptions& tls, const std::string& cert, const std::string& key,
                           const std::string& ca) {
  auto fail = [](absl::string_view flag, const std::string& path, absl::string_view why) {
    return absl::FailedPreconditionError(absl::StrCat(flag, ": '", path, "' ", why));
  };
  using Bio = std::unique_ptr<BIO, decltype(&BIO_free)>;
  auto bio = [](const std::string& pem) {
    return Bio(BIO_new_mem_buf(pem.data(), static_cast<int>(pem.size())), &BIO_free);
  };
  auto certificate = [&bio](const std::string& pem) {
    Bio in = bio(pem);
    return std::unique_ptr<X509, decltype(&X509_free)>(
        PEM_read_bio_X509(in.get(), nullptr, nullptr, nullptr), &X509_free);
  };
  auto x509 = certificate(cert);
  if (x509 == nullptr) return fail("--tls_cert", tls.cert_file, "holds no PEM certificate");
  Bio key_bio = bio(key);
  std::unique_ptr<EVP_PKEY, decltype(&EVP_PKEY_free)> pkey(
      PEM_read_bio_PrivateKey(key_bio.get(), nullptr, nullptr, nullptr), &EVP_PKEY_free);
  if (pkey == nullptr) {
    return fail("--tls_key", tls.key_file, "holds no PEM private key (or it is encrypted)");
  }
  if (X509_check_private_key(x509.get(), pkey.get()) != 1) {
    return fail("--tls_key", tls.key_file,
                absl::StrCat("does not match the certificate in ", tls.cert_file));
  }
  if (X509_cmp_current_time(X509_get0_notAfter(x509.get())) < 0) {
    return fail("--tls_cert", tls.cert_file, "has expired");
  }
  if (!tls.client_ca_file.empty() && certificate(ca) == nullptr) {
    return fail("--tls_client_ca", tls.client_ca_file, "holds no PEM certificate");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeCredentials(
    const ServerOptions& options) {
  const TlsOptions& tls = options.tls;
  if (!tls.enabled()) {
    if (!tls.client_ca_file.empty()) {
      return absl::InvalidArgumentError("--tls_client_ca needs --tls_cert and --tls_key");
    }
    if (!IsLocalAddress(options.listen_address) && !options.insecure) {
      return absl::FailedPreconditionError(absl::StrCat(
          "--listen=", options.listen_address,
          " is not loopback or a unix socket: serve TLS (--tls_cert, --tls_key) or pass "
          "--insecure to serve plaintext there anyway"));
    }
    if (!IsLocalAddress(options.listen_address)) {
      LogWarning("serving PLAINTEXT on ", options.listen_address,
                 " (--insecure): anyone on the network can read and, without --auth_file, "
                 "change the tree");
    }
    return grpc::InsecureServerCredentials();
  }
  if (tls.cert_file.empty() || tls.key_file.empty()) {
    return absl::InvalidArgumentError("TLS needs both --tls_cert and --tls_key");
  }
  FRAMETREE_ASSIGN_OR_RETURN(std::string cert, ReadPem(tls.cert_file, "--tls_cert"));
  FRAMETREE_ASSIGN_OR_RETURN(std::string key, ReadPem(tls.key_file, "--tls_key"));
  std::string ca;
  if (!tls.client_ca_file.empty()) {
    FRAMETREE_ASSIGN_OR_RETURN(ca, ReadPem(tls.client_ca_file, "--tls_client_ca"));
  }
  FRAMETREE_RETURN_IF_ERROR(CheckTlsFiles(tls, cert, key, ca));
  grpc::SslServerCredentialsOptions ssl(
      ca.empty() ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                 : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  ssl.pem_root_certs = ca;
  ssl.pem_key_cert_pairs.push_back({key, cert});
  return grpc::SslServerCredentials(ssl);
}

}  // namespace

absl::StatusOr<std::unique_ptr<Server>> Server::Start(const ServerOptions& options) {
  if (absl::Status s = ValidateListenAddress(options.listen_address); !s.ok()) return s;
  FRAMETREE_ASSIGN_OR_RETURN(std::shared_ptr<grpc::ServerCredentials> credentials,
                             MakeCredentials(options));
  FRAMETREE_ASSIGN_OR_RETURN(std::shared_ptr<Authorizer> authorizer,
                             Authorizer::Create(options.auth));

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();

  absl::StatusOr<std::unique_ptr<store::Store>> store = store::OpenAnyStore(options.store);
  if (!store.ok()) return store.status();
  ServiceOptions service_options = options.service;
  service_options.auth = authorizer;
  absl::StatusOr<std::unique_ptr<FrameTreeService>> service =
      FrameTreeService::Create(options.tree, service_options, *std::move(store));
  if (!service.ok()) return service.status();
  std::unique_ptr<Server> server(new Server());
  server->authorizer_ = std::move(authorizer);
  server->service_ = *std::move(service);
  grpc::ServerBuilder builder;
  const bool reflection =
      options.reflection == ReflectionMode::kOn ||
      (options.reflection == ReflectionMode::kAuto && !server->authorizer_->enabled());
  if (!reflection) builder.SetOption(std::make_unique<WithoutReflection>());
  builder.RegisterService(server->service_.get());
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(std::make_unique<RequestParseErrors>());
  builder.experimental().SetInterceptorCreators(std::move(interceptors));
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
  builder.AddChannelArgument(GRPC_ARG_MAX_CONCURRENT_STREAMS, options.max_concurrent_streams);
  builder.AddChannelArgument(GRPC_ARG_MAX_METADATA_SIZE, options.max_metadata_bytes);
  grpc::ResourceQuota quota("frametree-server");
  quota.Resize(static_cast<size_t>(options.memory_quota_bytes));
  builder.SetResourceQuota(quota);
  builder.AddListeningPort(options.listen_address, credentials, &server->port_);
  server->server_ = builder.BuildAndStart();
  if (server->server_ == nullptr) {
    return absl::UnavailableError(absl::StrCat("cannot listen on '", options.listen_address,
                                               "' (address in use, not local, or not permitted)"));
  }
  if (absl::StartsWith(options.listen_address, "unix:")) server->port_ = 0;
  server->trimmer_ = std::make_unique<MemoryTrimmer>();
  const store::ReplicatedStore* replicated = server->service_->store().replicated();
  // Health answers for the server ("") and for the service by name, always alike: the
  // SetServingStatus(bool) calls below and at shutdown set every name registered here.
  grpc::HealthCheckServiceInterface* health = server->server_->GetHealthCheckService();
  health->SetServingStatus(v1::FrameTree::service_full_name(), replicated == nullptr);
  if (replicated == nullptr) {
    health->SetServingStatus(true);
    return server;
  }
  // A replica serves (health SERVING) only while it follows the change stream and has caught up.
  health->SetServingStatus(false);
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

absl::Status Server::ReloadAuth() {
  FRAMETREE_RETURN_IF_ERROR(authorizer_->Reload());
  service_->RevalidateWatches();
  return absl::OkStatus();
}

void Server::Shutdown(absl::Duration grace) {
  if (shut_down_ || server_ == nullptr) return;
  shut_down_ = true;
  stop_health_.Notify();
  if (health_thread_.joinable()) health_thread_.join();
  server_->GetHealthCheckService()->SetServingStatus(false);
  service_->BeginShutdown(absl::Now() + std::min(grace, absl::Seconds(1)));
  // Drain: for a moment calls still arriving are answered UNAVAILABLE by the service, which
  // clients retry elsewhere or later; once gRPC shuts down, it drops (CANCELLED) every call
  // that arrives before its GOAWAY reaches the client. Clients that back off on UNAVAILABLE
  // stop sending meanwhile.
  absl::SleepFor(std::min(grace / 4, kShutdownDrain));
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
