// Channels to a frametree server, with the settings every frametree client shares.
#ifndef FRAMETREE_CLIENT_CHANNEL_H_
#define FRAMETREE_CLIENT_CHANNEL_H_

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "absl/time/time.h"

namespace frametree::client {

struct ChannelOptions {
  // Keepalive pings keep long watch streams honest across idle NATs and half-open peers.
  absl::Duration keepalive_time = absl::Seconds(30);
  absl::Duration keepalive_timeout = absl::Seconds(10);
  int max_receive_message_bytes = 64 << 20;
};

// A channel to "host:port" or "unix:/path" (plaintext).
std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address,
                                           const ChannelOptions& options = {});

}  // namespace frametree::client

#endif  // FRAMETREE_CLIENT_CHANNEL_H_
