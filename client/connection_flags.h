// The connection settings every frametree tool takes from its flags (the CLI, frametree-web):
// one reading of them, so that the tools agree on what --tls, --ca, --token_file... mean.
#ifndef FRAMETREE_CLIENT_CONNECTION_FLAGS_H_
#define FRAMETREE_CLIENT_CONNECTION_FLAGS_H_

#include <string>

#include "absl/status/status.h"
#include "client/client.h"

namespace frametree::client {

struct ConnectionFlags {
  bool tls = false;  // TLS trusting the system's CA certificates (also implied by a file below)
  std::string ca_file, cert_file, key_file;
  std::string tls_server_name;
  std::string token_file;  // the bearer token's file (its first line)
  std::string token;       // the token when there is no token_file (e.g. $FRAMETREE_TOKEN)
};

// Sets options->channel.tls and options->token from `flags`: TLS when `tls` or any file is
// given (LoadTls's errors), the token from token_file, trimmed (INVALID_ARGUMENT naming
// --token_file when it cannot be read or is empty), else `token`.
absl::Status ApplyConnectionFlags(const ConnectionFlags& flags, ClientOptions* options);

}  // namespace frametree::client

#endif  // FRAMETREE_CLIENT_CONNECTION_FLAGS_H_
