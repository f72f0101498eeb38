// frametree: the command-line client. Human-readable output by default, --json for scripts
// (one JSON object per result or event). Every error prints "frametree: CODE: message" and exits
// with the code of its class (client/exit_codes.h).
#include <cstdint>
#include <cstdio>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/reflection.h"
#include "absl/flags/usage.h"
#include "absl/flags/usage_config.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "client/cli_commands.h"
#include "client/cli_common.h"
#include "client/exit_codes.h"

namespace {

using frametree::cli::Env;

std::string DefaultServer() { return Env("FRAMETREE_SERVER", "127.0.0.1:50051"); }

}  // namespace

// Global flags.
ABSL_FLAG(std::string, server, DefaultServer(),
          "Server address: HOST:PORT or unix:/path (default: $FRAMETREE_SERVER, else "
          "127.0.0.1:50051).");
ABSL_FLAG(std::string, ca, Env("FRAMETREE_CA"),
          "TLS: PEM CA certificate(s) to verify the server with (default: $FRAMETREE_CA). "
          "Giving --ca, --cert or --tls turns TLS on.");
ABSL_FLAG(std::string, cert, Env("FRAMETREE_CERT"),
          "mTLS: PEM client certificate chain (default: $FRAMETREE_CERT); needs --key.");
ABSL_FLAG(std::string, key, Env("FRAMETREE_KEY"),
          "mTLS: PEM private key of --cert (default: $FRAMETREE_KEY).");
ABSL_FLAG(bool, tls, false, "TLS, trusting the system's CA certificates (without --ca).");
ABSL_FLAG(std::string, tls_server_name, Env("FRAMETREE_TLS_SERVER_NAME"),
          "TLS: the name to expect in the server's certificate (default: "
          "$FRAMETREE_TLS_SERVER_NAME, else the host of --server).");
ABSL_FLAG(std::string, token_file, Env("FRAMETREE_TOKEN_FILE"),
          "A file holding the bearer token to send (default: $FRAMETREE_TOKEN_FILE; the token "
          "itself may also come from $FRAMETREE_TOKEN). Never give a token on the command line.");
ABSL_FLAG(absl::Duration, timeout, absl::Seconds(5),
          "Deadline of each call, retries of reads included (watch: see --duration).");
ABSL_FLAG(bool, json, false, "Print one JSON object per result or event, for scripts.");
// put / load / delete.
ABSL_FLAG(std::string, parent, "", "put: the parent frame (none: a root).");
ABSL_FLAG(std::string, translation, "0,0,0", "put: X,Y,Z of the frame's origin in the parent, m.");
ABSL_FLAG(std::string, quaternion, "", "put: rotation as W,X,Y,Z (Hamilton, unit).");
ABSL_FLAG(std::string, rpy, "",
          "put: rotation as ROLL,PITCH,YAW (R = Rz(yaw) Ry(pitch) Rx(roll)); radians, or degrees "
          "with --degrees.");
ABSL_FLAG(std::string, axis_angle, "",
          "put: rotation as AX,AY,AZ,ANGLE (axis normalised); radians, or degrees with --degrees.");
ABSL_FLAG(bool, degrees, false, "put: --rpy and --axis_angle angles are in degrees.");
ABSL_FLAG(bool, static, false, "put: a static frame (default: a dynamic frame's sample).");
ABSL_FLAG(std::string, stamp, "",
          "put: the sample's time: now, RFC 3339 or seconds since the epoch (default: the "
          "server's commit time).");
ABSL_FLAG(std::string, authority, "", "put/load/delete: who makes the change.");
ABSL_FLAG(bool, recursive, false, "delete: delete whole subtrees.");
// reads.
ABSL_FLAG(int64_t, at_revision, 0,
          "get/tree/lookup/apply/compose: read this revision (0 = newest).");
ABSL_FLAG(bool, dot, false, "tree: print Graphviz dot instead of an indented tree.");
ABSL_FLAG(std::string, at, "",
          "lookup/apply/compose/watch: evaluate dynamic frames at this time (now, RFC 3339 or "
          "seconds since the epoch) instead of at their newest samples.");
ABSL_FLAG(bool, latest_common, false,
          "lookup/apply/compose/watch: at the newest time every dynamic frame on the path covers "
          "(tf2's time 0).");
ABSL_FLAG(bool, matrix, false, "lookup/compose: print the 4x4 matrix too.");
ABSL_FLAG(bool, path, false, "lookup: print the frames on the path.");
ABSL_FLAG(std::string, csv, "", "apply: read points (x,y,z per line) from this file; - = stdin.");
// watch.
ABSL_FLAG(int64_t, count, 0,
          "watch: stop after this many events; mirror: after this many status lines (0 = no "
          "limit).");
ABSL_FLAG(absl::Duration, duration, absl::InfiniteDuration(), "watch: stop after this long.");
ABSL_FLAG(int64_t, from_revision, 0,
          "watch (tree): deliver the revisions after this one (0 = the current tree first).");
ABSL_FLAG(std::string, root, "", "watch (tree), mirror: only this subtree.");
// mirror.
ABSL_FLAG(absl::Duration, interval, absl::Seconds(1), "mirror: time between two status lines.");
ABSL_FLAG(absl::Duration, staleness_bound, absl::ZeroDuration(),
          "mirror: the mirror counts as stale (its reads would fail UNAVAILABLE) once nothing "
          "was heard from the server for longer than this (0 = no bound).");
ABSL_FLAG(int32_t, retained_revisions, 64,
          "mirror: how many revisions the mirror keeps readable with at_revision.");

namespace frametree::cli {
namespace {

// ------------------------------------------------------------------------------ main

struct Command {
  std::string synopsis;
  std::function<int(const std::vector<std::string>&)> run;
};

const std::map<std::string, Command>& Commands() {
  static const auto* commands = new std::map<std::string, Command>{
      {"put",
       {"put NAME [--parent=P] [--translation=X,Y,Z] [--quaternion=W,X,Y,Z | --rpy=R,P,Y | "
        "--axis_angle=AX,AY,AZ,A] [--degrees] [--static] [--stamp=TIME]\n"
        "                     create or update one frame (a dynamic frame's sample unless "
        "--static; no parent: a root)",
        Put}},
      {"load",
       {"load FILE          a whole tree from YAML or JSON (docs/cli.md), atomically", Load}},
      {"delete", {"delete NAME...     [--recursive] delete frames (and subtrees)", Delete}},
      {"get", {"get NAME           one frame: pose, kind, samples, authority", Get}},
      {"tree", {"tree [ROOT]        the forest or a subtree with poses [--dot: Graphviz]", Tree}},
      {"lookup",
       {"lookup TARGET SOURCE  X_TARGET_SOURCE [--at=TIME | --latest_common] [--at_revision=R] "
        "[--matrix] [--path]",
        Lookup}},
      {"apply",
       {"apply TARGET SOURCE [X,Y,Z...]  p_TARGET = X_TARGET_SOURCE * p_SOURCE [--csv=FILE|-; "
        "stdin when no point is given]",
        Apply}},
      {"compose",
       {"compose TERM...    product of A:B lookups and pose:X,Y,Z[,W,QX,QY,QZ] terms (^-1: "
        "inverse)",
        Compose}},
      {"watch",
       {"watch [TARGET SOURCE]  one line per tree change, or per change of X_TARGET_SOURCE "
        "[--count=N] [--duration=D]",
        Watch}},
      {"mirror",
       {"mirror [ROOT]      a copy of the tree (or of ROOT's subtree) in this process, kept "
        "current: one status line per --interval [--count=N] [--staleness_bound=D] "
        "[--retained_revisions=N]",
        Mirror}},
      {"health", {"health [SERVICE]   exit 0 if the server is SERVING (grpc.health.v1)", Health}},
      {"stats", {"stats              the server's counters", Stats}},
  };
  return *commands;
}

std::string UsageText() {
  std::string usage =
      "inspect and edit the frames of a frametree server.\n"
      "Usage: frametree [--server=ADDR] [--timeout=5s] [--json] COMMAND [ARGS...]\n"
      "Times: now, RFC 3339 (2026-01-01T00:00:00.5Z) or seconds since the epoch. Flags may be "
      "spelled with - or _ (--at-revision = --at_revision).\n"
      "Commands:\n";
  for (const auto& [name, command] : Commands()) {
    absl::StrAppend(&usage, "  ", command.synopsis, "\n");
  }
  absl::StrAppend(&usage,
                  "Exit codes: 0 ok, 1 other error, 2 usage, 3 unavailable/deadline, 4 not found, "
                  "5 invalid argument, 6 failed precondition/out of range/aborted, "
                  "7 unauthenticated/permission denied, 8 resource exhausted.");
  return usage;
}

bool LooksNumeric(const std::string& arg) {
  return arg.size() >= 2 && arg[0] == '-' && (absl::ascii_isdigit(arg[1]) || arg[1] == '.');
}

// Rewrites argv for absl: "--at-revision" -> "--at_revision"; "--flag VALUE" joined; every
// positional argument (negative numbers such as -1,2,3 included) moved after "--", in order.
std::vector<std::string> NormaliseArgs(int argc, char** argv) {
  std::vector<std::string> flags = {argv[0]};
  std::vector<std::string> positional;
  bool rest_positional = false;
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    if (rest_positional || arg == "-" || arg.empty() || arg[0] != '-' || LooksNumeric(arg)) {
      positional.push_back(arg);
      continue;
    }
    if (arg == "--") {
      rest_positional = true;
      continue;
    }
    const size_t dashes = arg.rfind("--", 0) == 0 ? 2 : 1;
    const size_t eq = arg.find('=');
    std::string name =
        arg.substr(dashes, eq == std::string::npos ? std::string::npos : eq - dashes);
    for (char& c : name) {
      if (c == '-') c = '_';
    }
    std::string value = eq == std::string::npos ? "" : arg.substr(eq);
    if (eq == std::string::npos && i + 1 < argc) {
      const absl::CommandLineFlag* flag = absl::FindCommandLineFlag(name);
      if (flag != nullptr && !flag->IsOfType<bool>()) value = absl::StrCat("=", argv[++i]);
    }
    flags.push_back(absl::StrCat("--", name, value));
  }
  flags.push_back("--");
  flags.insert(flags.end(), positional.begin(), positional.end());
  return flags;
}

}  // namespace
}  // namespace frametree::cli

int main(int argc, char** argv) {
  namespace cli = frametree::cli;
  // --help lists this program's own flags (abseil's default filter matches on the binary name).
  absl::FlagsUsageConfig usage_config;
  usage_config.contains_help_flags = [](absl::string_view file) {
    return !absl::StrContains(file, "absl/");
  };
  usage_config.contains_helpshort_flags = usage_config.contains_help_flags;
  absl::SetFlagsUsageConfig(usage_config);
  absl::SetProgramUsageMessage(cli::UsageText());
  std::vector<std::string> normalised = cli::NormaliseArgs(argc, argv);
  std::vector<char*> normalised_argv;
  for (std::string& arg : normalised) normalised_argv.push_back(arg.data());
  std::vector<char*> positional =
      absl::ParseCommandLine(static_cast<int>(normalised_argv.size()), normalised_argv.data());
  if (positional.size() < 2) {
    std::fprintf(stderr, "%s\n", cli::UsageText().c_str());
    return frametree::client::kExitUsage;
  }
  auto it = cli::Commands().find(positional[1]);
  if (it == cli::Commands().end()) {
    std::fprintf(stderr, "frametree: unknown command '%s'\n%s\n", positional[1],
                 cli::UsageText().c_str());
    return frametree::client::kExitUsage;
  }
  return it->second.run(std::vector<std::string>(positional.begin() + 2, positional.end()));
}
