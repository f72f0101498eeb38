#include "client/connection_flags.h"

#include <fstream>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "client/channel.h"

namespace frametree::client {

absl::Status ApplyConnectionFlags(const ConnectionFlags& flags, ClientOptions* options) {
  if (flags.tls || !flags.ca_file.empty() || !flags.cert_file.empty() || !flags.key_file.empty()) {
    absl::StatusOr<TlsOptions> tls = LoadTls(flags.ca_file, flags.cert_file, flags.key_file);
    if (!tls.ok()) return tls.status();
    options->channel.tls = *std::move(tls);
    options->channel.tls.server_name = flags.tls_server_name;
  }
  if (flags.token_file.empty()) {
    options->token = flags.token;
    return absl::OkStatus();
  }
  std::ifstream in(flags.token_file);
  if (!in) {
    return absl::InvalidArgumentError(
        absl::StrCat("--token_file: cannot read '", flags.token_file, "'"));
  }
  std::string token;
  std::getline(in, token);
  options->token = std::string(absl::StripAsciiWhitespace(token));
  if (options->token.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("--token_file: '", flags.token_file, "' is empty"));
  }
  return absl::OkStatus();
}

}  // namespace frametree::client
