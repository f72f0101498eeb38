// frametree: the command-line client.
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/flags/usage_config.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/time.h"
#include "client/channel.h"
#include "client/exit_codes.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace {

std::string DefaultServer() {
  const char* env = std::getenv("FRAMETREE_SERVER");
  return env != nullptr && *env != '\0' ? env : "127.0.0.1:50051";
}

}  // namespace

ABSL_FLAG(std::string, server, DefaultServer(),
          "Server address: HOST:PORT or unix:/path (default: $FRAMETREE_SERVER, else "
          "127.0.0.1:50051).");
ABSL_FLAG(absl::Duration, timeout, absl::Seconds(5), "Deadline of each call.");
ABSL_FLAG(bool, json, false, "Print one JSON object per result or event, for scripts.");

namespace frametree::client {
namespace {

const char* CodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return "OK";
    case grpc::StatusCode::CANCELLED:
      return "CANCELLED";
    case grpc::StatusCode::UNKNOWN:
      return "UNKNOWN";
    case grpc::StatusCode::INVALID_ARGUMENT:
      return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND:
      return "NOT_FOUND";
    case grpc::StatusCode::ALREADY_EXISTS:
      return "ALREADY_EXISTS";
    case grpc::StatusCode::PERMISSION_DENIED:
      return "PERMISSION_DENIED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::FAILED_PRECONDITION:
      return "FAILED_PRECONDITION";
    case grpc::StatusCode::ABORTED:
      return "ABORTED";
    case grpc::StatusCode::OUT_OF_RANGE:
      return "OUT_OF_RANGE";
    case grpc::StatusCode::UNIMPLEMENTED:
      return "UNIMPLEMENTED";
    case grpc::StatusCode::INTERNAL:
      return "INTERNAL";
    case grpc::StatusCode::UNAVAILABLE:
      return "UNAVAILABLE";
    case grpc::StatusCode::DATA_LOSS:
      return "DATA_LOSS";
    case grpc::StatusCode::UNAUTHENTICATED:
      return "UNAUTHENTICATED";
    default:
      return "UNKNOWN";
  }
}

// Prints "frametree: CODE: message" and returns the exit code of the error's class.
int Fail(const grpc::Status& status) {
  std::fprintf(stderr, "frametree: %s: %s\n", CodeName(status.error_code()),
               status.error_message().c_str());
  return ExitCodeFor(status.error_code());
}

void SetDeadline(grpc::ClientContext& context) {
  context.set_deadline(
      std::chrono::system_clock::now() +
      std::chrono::microseconds(absl::ToInt64Microseconds(absl::GetFlag(FLAGS_timeout))));
}

// health [SERVICE]: exit 0 when the server reports SERVING.
int Health(const std::vector<std::string>& args) {
  if (args.size() > 1) {
    std::fprintf(stderr, "frametree: usage: frametree health [SERVICE]\n");
    return kExitUsage;
  }
  auto stub = grpc::health::v1::Health::NewStub(MakeChannel(absl::GetFlag(FLAGS_server)));
  grpc::health::v1::HealthCheckRequest request;
  if (!args.empty()) request.set_service(args[0]);
  grpc::health::v1::HealthCheckResponse response;
  grpc::ClientContext context;
  SetDeadline(context);
  grpc::Status status = stub->Check(&context, request, &response);
  if (!status.ok()) return Fail(status);
  const std::string name =
      grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
  if (absl::GetFlag(FLAGS_json)) {
    std::printf("{\"server\":\"%s\",\"status\":\"%s\"}\n", absl::GetFlag(FLAGS_server).c_str(),
                name.c_str());
  } else {
    std::printf("%s %s\n", absl::GetFlag(FLAGS_server).c_str(), name.c_str());
  }
  return response.status() == grpc::health::v1::HealthCheckResponse::SERVING ? kExitOk
                                                                             : kExitUnavailable;
}

struct Command {
  std::string synopsis;
  std::function<int(const std::vector<std::string>&)> run;
};

const std::map<std::string, Command>& Commands() {
  static const auto* commands = new std::map<std::string, Command>{
      {"health", {"health [SERVICE]   exit 0 if the server is SERVING (grpc.health.v1)", Health}},
  };
  return *commands;
}

std::string Usage() {
  std::string usage =
      "inspect and edit the frames of a frametree server.\n"
      "Usage: frametree [--server=ADDR] [--timeout=5s] [--json] COMMAND [ARGS...]\n"
      "Commands:\n";
  for (const auto& [name, command] : Commands())
    absl::StrAppend(&usage, "  ", command.synopsis, "\n");
  absl::StrAppend(&usage,
                  "Exit codes: 0 ok, 1 other error, 2 usage, 3 unavailable/deadline, 4 not found, "
                  "5 invalid argument, 6 failed precondition/out of range/aborted, "
                  "7 unauthenticated/permission denied, 8 resource exhausted.");
  return usage;
}

}  // namespace
}  // namespace frametree::client

int main(int argc, char** argv) {
  using frametree::client::Commands;
  // --help lists this program's own flags (abseil's default filter matches on the binary name).
  absl::FlagsUsageConfig usage_config;
  usage_config.contains_help_flags = [](absl::string_view file) {
    return !absl::StrContains(file, "absl/");
  };
  usage_config.contains_helpshort_flags = usage_config.contains_help_flags;
  absl::SetFlagsUsageConfig(usage_config);
  absl::SetProgramUsageMessage(frametree::client::Usage());
  std::vector<char*> positional = absl::ParseCommandLine(argc, argv);
  if (positional.size() < 2) {
    std::fprintf(stderr, "%s\n", frametree::client::Usage().c_str());
    return frametree::client::kExitUsage;
  }
  auto it = Commands().find(positional[1]);
  if (it == Commands().end()) {
    std::fprintf(stderr, "frametree: unknown command '%s'\n%s\n", positional[1],
                 frametree::client::Usage().c_str());
    return frametree::client::kExitUsage;
  }
  return it->second.run(std::vector<std::string>(positional.begin() + 2, positional.end()));
}
