#include "client/cli_common.h"

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <utility>

#include "absl/flags/flag.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "client/cli_flags.h"
#include "client/cli_format.h"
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
  const std::string ca = absl::GetFlag(FLAGS_ca), cert = absl::GetFlag(FLAGS_cert),
                    key = absl::GetFlag(FLAGS_key);
  if (absl::GetFlag(FLAGS_tls) || !ca.empty() || !cert.empty() || !key.empty()) {
    absl::StatusOr<client::TlsOptions> tls = client::LoadTls(ca, cert, key);
    if (!tls.ok()) return tls.status();
    options.channel.tls = *std::move(tls);
    options.channel.tls.server_name = absl::GetFlag(FLAGS_tls_server_name);
  }
  if (const std::string file = absl::GetFlag(FLAGS_token_file); !file.empty()) {
    std::ifstream in(file);
    if (!in) {
      return absl::InvalidArgumentError(absl::StrCat("--token_file: cannot read '", file, "'"));
    }
    std::getline(in, options.token);
    options.token = std::string(absl::StripAsciiWhitespace(options.token));
    if (options.token.empty()) {
      return absl::InvalidArgumentError(absl::StrCat("--token_file: '", file, "' is empty"));
    }
  } else {
    options.token = Env("FRAMETREE_TOKEN");
  }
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
