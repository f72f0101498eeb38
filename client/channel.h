// Channels to a frametree server, with the settings every frametree client shares.
#ifndef FRAMETREE_CLIENT_CHANNEL_H_
#define FRAMETREE_CLIENT_CHANNEL_H_

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "absl/time/time.h"

namespace frametree::client {

// TLS to the server, as PEM text (LoadTls reads files). With `root_certs` empty, the system's
// CA certificates are trusted. A client certificate and key are for mTLS.
struct TlsOptions {
  bool enabled = false;
  std::string root_certs;
  std::string cert_chain;
  std::string private_key;
  // Expect this name in the server's certificate instead of the address's host.
  std::string server_name;
};

// TLS options from files ("" = not given): NOT_FOUND naming the file if one cannot be read,
// INVALID_ARGUMENT if only one of cert/key is given.
absl::StatusOr<TlsOptions> LoadTls(const std::string& ca_file, const std::string& cert_file,
                                   const std::string& key_file);

struct ChannelOptions {
  // Keepalive pings keep long watch streams honest across idle NATs and half-open peers.
  absl::Duration keepalive_time = absl::Seconds(30);
  absl::Duration keepalive_timeout = absl::Seconds(10);
  int max_receive_message_bytes = 64 << 20;
  // The channel's own reconnection backoff after a failed connection attempt: gRPC's defaults
  // (1 s growing to 120 s) would leave a restarted server unreachable for minutes; calls made
  // while the channel waits fail at once with UNAVAILABLE.
  absl::Duration initial_reconnect_backoff = absl::Milliseconds(100);
  absl::Duration max_reconnect_backoff = absl::Seconds(2);
  // The least time one connection attempt (TCP + HTTP/2 handshake) is given. gRPC reads it
  // from GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, so that argument is left at this, not at the backoff.
  absl::Duration min_connect_timeout = absl::Seconds(20);
  TlsOptions tls;
};

// A channel to "host:port" or "unix:/path": TLS when options.tls.enabled, else plaintext.
std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address,
                                           const ChannelOptions& options = {});

}  // namespace frametree::client

#endif  // FRAMETREE_CLIENT_CHANNEL_H_
