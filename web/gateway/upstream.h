// The gateway's connection to the frametree server: the CLI's flags (--server, --tls, --ca,
// --cert, --key, --tls_server_name, --token_file, $FRAMETREE_TOKEN), read the same way.
#ifndef FRAMETREE_WEB_GATEWAY_UPSTREAM_H_
#define FRAMETREE_WEB_GATEWAY_UPSTREAM_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "client/client.h"

namespace frametree::web {

// A client of --server with the TLS and token flags (INVALID_ARGUMENT / NOT_FOUND for a file
// that cannot be read).
absl::StatusOr<std::unique_ptr<Client>> ConnectUpstream();
// Whether `host` (an IP address, without brackets) is 127.0.0.0/8 or ::1.
bool IsLoopbackAddress(const std::string& host);
// Whether the authority of a Host header or an Origin ("host", "host:port", "[v6]:port",
// with "scheme://" for an Origin) names this machine: localhost or a loopback address. The
// gateway's answer to DNS rebinding: a page of another site that a name rebound to 127.0.0.1
// still sends its own name.
bool IsLoopbackAuthority(const std::string& authority);
// "IP:PORT" (or "[IPv6]:PORT") of a listen flag: INVALID_ARGUMENT naming the flag when it is not
// one.
absl::Status ParseListen(const std::string& text, const std::string& flag, std::string* host,
                         int* port);

}  // namespace frametree::web

#endif  // FRAMETREE_WEB_GATEWAY_UPSTREAM_H_
