#include "web/gateway/upstream.h"

#include <arpa/inet.h>

#include <cstdlib>
#include <cstring>
#include <string>
#include <utility>

#include "absl/flags/flag.h"
#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "client/connection_flags.h"

namespace {
std::string Env(const char* name, const char* fallback = "") {
  const char* env = std::getenv(name);
  return env != nullptr && *env != '\0' ? env : fallback;
}
}  // namespace

ABSL_FLAG(std::string, server, Env("FRAMETREE_SERVER", "127.0.0.1:50051"),
          "The frametree server: HOST:PORT or unix:/path (default $FRAMETREE_SERVER).");
ABSL_FLAG(std::string, ca, Env("FRAMETREE_CA"), "TLS: PEM CA certificate(s) to trust.");
ABSL_FLAG(std::string, cert, Env("FRAMETREE_CERT"), "mTLS: PEM client certificate chain.");
ABSL_FLAG(std::string, key, Env("FRAMETREE_KEY"), "mTLS: PEM private key of --cert.");
ABSL_FLAG(bool, tls, false, "TLS, trusting the system's CA certificates (without --ca).");
ABSL_FLAG(std::string, tls_server_name, Env("FRAMETREE_TLS_SERVER_NAME"),
          "TLS: expect this name in the server's certificate.");
ABSL_FLAG(std::string, token_file, Env("FRAMETREE_TOKEN_FILE"),
          "A file holding the bearer token (else $FRAMETREE_TOKEN).");

namespace frametree::web {

absl::StatusOr<std::unique_ptr<Client>> ConnectUpstream() {
  ClientOptions options;
  const client::ConnectionFlags flags{
      .tls = absl::GetFlag(FLAGS_tls),
      .ca_file = absl::GetFlag(FLAGS_ca),
      .cert_file = absl::GetFlag(FLAGS_cert),
      .key_file = absl::GetFlag(FLAGS_key),
      .tls_server_name = absl::GetFlag(FLAGS_tls_server_name),
      .token_file = absl::GetFlag(FLAGS_token_file),
      .token = Env("FRAMETREE_TOKEN"),
  };
  if (absl::Status s = client::ApplyConnectionFlags(flags, &options); !s.ok()) return s;
  return Client::Connect(absl::GetFlag(FLAGS_server), options);
}

bool IsLoopbackAddress(const std::string& host) {
  unsigned char addr[16];
  if (inet_pton(AF_INET, host.c_str(), addr) == 1) return addr[0] == 127;
  if (inet_pton(AF_INET6, host.c_str(), addr) != 1) return false;
  static const unsigned char kLoopback6[16] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1};
  return std::memcmp(addr, kLoopback6, 16) == 0;
}

bool IsLoopbackAuthority(const std::string& authority) {
  std::string a = authority;
  if (const std::size_t scheme = a.find("://"); scheme != std::string::npos)
    a = a.substr(scheme + 3);
  std::string host;
  if (!a.empty() && a.front() == '[') {
    const std::size_t close = a.find(']');
    if (close == std::string::npos) return false;
    host = a.substr(1, close - 1);
    const std::string rest = a.substr(close + 1);
    if (!rest.empty() && rest.front() != ':') return false;
  } else {
    const std::size_t colon = a.find(':');
    host = a.substr(0, colon);
    if (colon != std::string::npos && a.find(':', colon + 1) != std::string::npos) return false;
  }
  return absl::AsciiStrToLower(host) == "localhost" || IsLoopbackAddress(host);
}

absl::Status ParseListen(const std::string& text, const std::string& flag, std::string* host,
                         int* port) {
  const std::size_t colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0) {
    return absl::InvalidArgumentError(absl::StrCat(flag, ": '", text, "' is not HOST:PORT"));
  }
  std::string h = text.substr(0, colon);
  if (h.size() > 2 && h.front() == '[' && h.back() == ']') h = h.substr(1, h.size() - 2);
  // An IP address, not a name: what is loopback is then decided on the address itself.
  unsigned char addr[16];
  if (inet_pton(AF_INET, h.c_str(), addr) != 1 && inet_pton(AF_INET6, h.c_str(), addr) != 1) {
    return absl::InvalidArgumentError(
        absl::StrCat(flag, ": '", h, "' is not an IP address (e.g. 127.0.0.1 or [::1])"));
  }
  int p = 0;
  if (!absl::SimpleAtoi(text.substr(colon + 1), &p) || p < 0 || p > 65535) {
    return absl::InvalidArgumentError(absl::StrCat(flag, ": '", text, "' has no port 0-65535"));
  }
  *host = std::move(h);
  *port = p;
  return absl::OkStatus();
}

}  // namespace frametree::web
