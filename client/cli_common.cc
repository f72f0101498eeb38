#include "client/cli_common.h"

#include <cstdio>
#include <cstdlib>
#include <string>
#include <utility>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "client/cli_flags.h"
#include "client/cli_format.h"
#include "client/connection_flags.h"
#include "client/exit_codes.h"

namespace frametree::cli {

std::string Env(const char* name, const char* fallback) {
  const char* env = std::getenv(name);
  return env != nullptr && *env != '\0' ? env : fallback;
}

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "frametree: %s: %s\n", StatusCodeName(status.code()),
               std::string(status.message()).c_str());
  return client::ExitCodeFor(static_cast<grpc::StatusCode>(status.code()));
}

int Usage(const std::string& synopsis) {
  std::fprintf(stderr, "frametree: usage: frametree %s\n", synopsis.c_str());
  return client::kExitUsage;
}

void Print(const std::string& text) { std::fwrite(text.data(), 1, text.size(), stdout); }
void PrintJson(const nlohmann::json& j) { std::printf("%s\n", j.dump().c_str()); }

absl::StatusOr<std::unique_ptr<Client>> Connect() {
  ClientOptions options;
  options.default_timeout = absl::GetFlag(FLAGS_timeout);
  options.authority = absl::GetFlag(FLAGS_authority);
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

absl::StatusOr<LookupTime> TimeFromFlags() {
  const std::string at = absl::GetFlag(FLAGS_at);
  if (!at.empty() && absl::GetFlag(FLAGS_latest_common)) {
    return absl::InvalidArgumentError("give --at or --latest_common, not both");
  }
  if (absl::GetFlag(FLAGS_latest_common)) return LookupTime::LatestCommon();
  if (at.empty()) return LookupTime::Latest();
  absl::StatusOr<TimeNs> t = ParseTime(at, "--at");
  if (!t.ok()) return t.status();
  return LookupTime::At(*t);
}

std::string TimeText(const std::optional<TimeNs>& t) {
  return t ? FormatTime(*t) : std::string("latest (no dynamic frame on the path)");
}

}  // namespace frametree::cli
