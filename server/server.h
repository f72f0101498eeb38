// frametree-server's assembly: options, the gRPC server with its services, start and a
// graceful stop. main() (server_main.cc) owns flags and signals; tests build a Server directly.
#ifndef FRAMETREE_SERVER_SERVER_H_
#define FRAMETREE_SERVER_SERVER_H_

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "absl/synchronization/notification.h"
#include "absl/time/time.h"
#include "frametree/core/frame_tree.h"
#include "server/auth.h"
#include "server/memory_trim.h"
#include "server/service.h"

namespace frametree::server {

// TLS for the listening port: a certificate chain and key (PEM files); with a client CA,
// clients must present a certificate it signed (mTLS).
struct TlsOptions {
  std::string cert_file;
  std::string key_file;
  std::string client_ca_file;
  bool enabled() const { return !cert_file.empty() || !key_file.empty(); }
};

enum class ReflectionMode {
  kAuto,  // on without an auth file, off with one
  kOn,    // on (open to every caller, like the health service)
  kOff,
};

struct ServerOptions {
  // "host:port" (IPv4, [IPv6] or a name) or "unix:/path/to/socket".
  std::string listen_address = "127.0.0.1:50051";
  // Largest request the server accepts (bigger: RESOURCE_EXHAUSTED).
  int max_receive_message_bytes = 64 << 20;
  // Against floods (one connection must not take the server's memory): the most concurrent
  // HTTP/2 streams per connection (more are refused with RST_STREAM), the memory gRPC may use
  // for connections and calls in all (a grpc::ResourceQuota; past it new streams are refused),
  // and the largest request metadata (headers) accepted.
  int max_concurrent_streams = 100;
  int64_t memory_quota_bytes = int64_t{256} << 20;
  int max_metadata_bytes = 16 << 10;
  // HTTP/2 keepalive pings on idle connections, so half-open peers of long watches go away.
  absl::Duration keepalive_time = absl::Seconds(30);
  absl::Duration keepalive_timeout = absl::Seconds(10);
  // Where revisions are kept: "memory", the path of the SQLite store file, or
  // "etcd://HOST:PORT,.../PREFIX" (a replica of a tree kept in etcd, see store/etcd_store.h).
  std::string store = "memory";
  // The frame tree (history limits, retained revisions, clock) and the service's limits.
  FrameTreeOptions tree;
  ServiceOptions service;
  TlsOptions tls;
  // Plaintext on an address other than loopback or a unix socket is refused unless this is set.
  bool insecure = false;
  // Tokens and certificate identities with roles (server/auth.h). Replaces service.auth.
  AuthOptions auth;
  ReflectionMode reflection = ReflectionMode::kAuto;
};

// True for unix sockets, 127.0.0.0/8, [::1] and localhost.
bool IsLocalAddress(absl::string_view address);

// Checks an address the way the server will use it; returns INVALID_ARGUMENT naming the flag.
absl::Status ValidateListenAddress(absl::string_view address);

class Server {
 public:
  // Opens the store, loads its last revision, builds and starts the server. Fails if the
  // store is unusable (FAILED_PRECONDITION, UNAVAILABLE, DATA_LOSS) or the address cannot be
  // bound (UNAVAILABLE).
  static absl::StatusOr<std::unique_ptr<Server>> Start(const ServerOptions& options);
  ~Server();

  // The port actually bound (useful with port 0); 0 for unix sockets.
  int port() const { return port_; }
  grpc::Server& grpc_server() { return *server_; }
  FrameTreeService& service() { return *service_; }
  Authorizer& authorizer() { return *authorizer_; }

  // Re-reads the auth file (SIGHUP), then ends the watch streams it no longer allows. On error
  // the policy in force stays and the error is returned.
  absl::Status ReloadAuth();

  // Marks health NOT_SERVING, ends watch streams with UNAVAILABLE, then stops: in-flight
  // calls get until `grace` to finish, then are cancelled; every write accepted by then is
  // answered and durable before this returns. Idempotent.
  void Shutdown(absl::Duration grace);
  // Blocks until the server has shut down.
  void Wait();

 private:
  Server() = default;
  std::shared_ptr<Authorizer> authorizer_;
  std::unique_ptr<FrameTreeService> service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  bool shut_down_ = false;
  std::unique_ptr<MemoryTrimmer> trimmer_;
  absl::Notification stop_health_;  // replicated store: ends health_thread_
  std::thread health_thread_;
};

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_SERVER_H_
