// frametree-server: the frame tree over gRPC.
#include <pthread.h>
#include <signal.h>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/flags/usage_config.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "server/log.h"
#include "server/protobuf_log.h"
#include "server/server.h"

ABSL_FLAG(std::string, listen, "127.0.0.1:50051",
          "Address to serve on: HOST:PORT (IPv4, [IPv6], or a name) or unix:/path/to.sock. "
          "Port 0 picks a free port (printed at start).");
ABSL_FLAG(int, max_message_mb, 64,
          "Largest request accepted, in MiB; bigger requests fail with RESOURCE_EXHAUSTED.");
ABSL_FLAG(int, max_concurrent_streams, 100,
          "Most concurrent HTTP/2 streams (calls and watches) per client connection; more are "
          "refused (the client retries them on another connection or later).");
ABSL_FLAG(int, memory_quota_mb, 256,
          "Memory gRPC may use for all connections and calls, in MiB (a resource quota): past it "
          "new streams are refused, so that no client can take the server's memory.");
ABSL_FLAG(int, max_metadata_kb, 16,
          "Largest request metadata (headers, e.g. the authorization token) accepted, in KiB.");
ABSL_FLAG(absl::Duration, shutdown_grace, absl::Seconds(5),
          "On SIGTERM/SIGINT: how long in-flight calls and watches may run before they are "
          "cancelled (keep below the container runtime's stop timeout, 10s by default).");
ABSL_FLAG(absl::Duration, keepalive_time, absl::Seconds(30),
          "Interval of HTTP/2 keepalive pings on idle connections.");
ABSL_FLAG(absl::Duration, history_window, absl::Seconds(10),
          "Default history of a dynamic frame: samples older than this behind its newest stamp "
          "are dropped (a frame may set its own).");
ABSL_FLAG(int, max_samples, 1000,
          "Default most samples kept per dynamic frame (a frame may set its own).");
ABSL_FLAG(int, retained_revisions, 64,
          "How many recent revisions stay readable with at_revision and resumable by WatchTree.");
ABSL_FLAG(int64_t, retained_bytes, frametree::kDefaultRetainedBytes,
          "Most bytes the retained revisions older than the newest may pin (their change events "
          "and the nodes, names and samples later writes replaced): past it the oldest are "
          "dropped before --retained_revisions would (the newest always stays); 0 = no byte "
          "bound.");
ABSL_FLAG(int, max_frames, 1000000,
          "Most frames the tree may hold; a write beyond it fails with RESOURCE_EXHAUSTED.");
ABSL_FLAG(int, max_batch, 10000,
          "Most operations in one PutFrames/DeleteFrames batch, samples in one upsert, lookups "
          "in one LookupBatch and terms in one Compose.");
ABSL_FLAG(int, max_watchers, 1000,
          "Most concurrent WatchTree + WatchTransform streams; more fail with RESOURCE_EXHAUSTED.");
ABSL_FLAG(int, watch_fanout_threads, 1,
          "Threads that write each commit's events to the watch streams, each taking the "
          "streams of whole client connections (1: the committing thread alone).");
ABSL_FLAG(std::string, store, "frametree.db",
          "Where committed revisions are kept: PATH of the embedded SQLite store (created if "
          "missing; every acknowledged write is on disk), 'memory' (lost on exit), or "
          "etcd://HOST:PORT[,HOST:PORT...]/PREFIX: a replica of a tree kept in an etcd v3 "
          "cluster under PREFIX (see README, Replicas on etcd).");
ABSL_FLAG(absl::Duration, replica_read_wait, absl::Seconds(2),
          "etcd replicas: how long a read naming an at_revision this replica has not applied "
          "yet waits for it (no thread is held) before OUT_OF_RANGE; 0 = answer at once.");
ABSL_FLAG(absl::Duration, keepalive_timeout, absl::Seconds(10),
          "A connection whose keepalive ping is not answered within this is closed.");
ABSL_FLAG(std::string, tls_cert, "", "PEM certificate chain to serve TLS with (needs --tls_key).");
ABSL_FLAG(std::string, tls_key, "", "PEM private key of --tls_cert.");
ABSL_FLAG(std::string, tls_client_ca, "",
          "PEM CA certificate(s): clients must present a certificate signed by one (mTLS).");
ABSL_FLAG(bool, insecure, false,
          "Allow plaintext on an address other than loopback or a unix socket (logged as a "
          "warning). Without it such a --listen needs --tls_cert/--tls_key.");
ABSL_FLAG(std::string, auth_file, "",
          "Tokens and certificate identities with roles and frame prefixes, one per line "
          "(README: Security); reloaded on SIGHUP. Empty: every caller may do everything.");
ABSL_FLAG(bool, read_outside_prefix, false,
          "Let credentials limited to frame prefixes read (look up, list, watch) frames "
          "outside them too; writes stay limited.");
ABSL_FLAG(std::string, reflection, "auto",
          "gRPC server reflection: on, off, or auto (on without --auth_file, off with it).");

namespace {

using frametree::server::LogError;
using frametree::server::LogInfo;

int Run() {
  frametree::server::ServerOptions options;
  options.listen_address = absl::GetFlag(FLAGS_listen);
  options.max_receive_message_bytes = absl::GetFlag(FLAGS_max_message_mb) << 20;
  options.max_concurrent_streams = absl::GetFlag(FLAGS_max_concurrent_streams);
  options.memory_quota_bytes = int64_t{absl::GetFlag(FLAGS_memory_quota_mb)} << 20;
  options.max_metadata_bytes = absl::GetFlag(FLAGS_max_metadata_kb) << 10;
  options.keepalive_time = absl::GetFlag(FLAGS_keepalive_time);
  options.keepalive_timeout = absl::GetFlag(FLAGS_keepalive_timeout);
  options.tree.default_history.window_ns =
      absl::ToInt64Nanoseconds(absl::GetFlag(FLAGS_history_window));
  options.tree.default_history.max_samples = absl::GetFlag(FLAGS_max_samples);
  options.tree.retained_revisions = absl::GetFlag(FLAGS_retained_revisions);
  options.tree.retained_bytes = absl::GetFlag(FLAGS_retained_bytes);
  options.service.max_frames = absl::GetFlag(FLAGS_max_frames);
  options.service.max_watchers = absl::GetFlag(FLAGS_max_watchers);
  options.service.watch_fanout_threads = absl::GetFlag(FLAGS_watch_fanout_threads);
  options.service.replica_read_wait = absl::GetFlag(FLAGS_replica_read_wait);
  if (options.service.replica_read_wait < absl::ZeroDuration() ||
      options.service.replica_read_wait > absl::Minutes(1)) {
    LogError("--replica_read_wait must be within 0s..1m, got ",
             absl::FormatDuration(options.service.replica_read_wait));
    return 2;
  }
  const int max_batch = absl::GetFlag(FLAGS_max_batch);
  options.service.limits.max_batch_operations = max_batch;
  options.service.limits.max_samples_per_frame_op = max_batch;
  options.service.limits.max_lookups_per_batch = max_batch;
  options.service.limits.max_compose_terms = max_batch;
  struct IntRange {
    const char* flag;
    int64_t value, lo, hi;
  };
  for (const IntRange& r : {
           IntRange{"--max_message_mb", absl::GetFlag(FLAGS_max_message_mb), 1, 1024},
           IntRange{"--max_concurrent_streams", absl::GetFlag(FLAGS_max_concurrent_streams), 1,
                    1 << 20},
           IntRange{"--memory_quota_mb", absl::GetFlag(FLAGS_memory_quota_mb), 16, 1 << 20},
           IntRange{"--max_metadata_kb", absl::GetFlag(FLAGS_max_metadata_kb), 1, 1024},
           IntRange{"--max_samples", absl::GetFlag(FLAGS_max_samples), 1, 1 << 24},
           IntRange{"--retained_revisions", absl::GetFlag(FLAGS_retained_revisions), 1, 1 << 20},
           IntRange{"--retained_bytes", absl::GetFlag(FLAGS_retained_bytes), 0, int64_t{1} << 40},
           IntRange{"--max_frames", absl::GetFlag(FLAGS_max_frames), 1, 1 << 30},
           IntRange{"--max_batch", max_batch, 1, 1 << 24},
           IntRange{"--max_watchers", absl::GetFlag(FLAGS_max_watchers), 0, 1 << 20},
           IntRange{"--watch_fanout_threads", absl::GetFlag(FLAGS_watch_fanout_threads), 1, 16},
           IntRange{"--history_window (ns)", options.tree.default_history.window_ns, 1, INT64_MAX},
       }) {
    if (r.value < r.lo || r.value > r.hi) {
      LogError(r.flag, " must be within ", r.lo, "..", r.hi, ", got ", r.value);
      return 2;
    }
  }
  options.store = absl::GetFlag(FLAGS_store);
  if (absl::Status s = frametree::server::ValidateListenAddress(options.listen_address); !s.ok()) {
    LogError(s.message());
    return 2;
  }
  options.tls.cert_file = absl::GetFlag(FLAGS_tls_cert);
  options.tls.key_file = absl::GetFlag(FLAGS_tls_key);
  options.tls.client_ca_file = absl::GetFlag(FLAGS_tls_client_ca);
  options.insecure = absl::GetFlag(FLAGS_insecure);
  options.auth.file = absl::GetFlag(FLAGS_auth_file);
  options.auth.read_outside_prefix = absl::GetFlag(FLAGS_read_outside_prefix);
  if (!options.tls.enabled() && !options.insecure &&
      !frametree::server::IsLocalAddress(options.listen_address)) {
    LogError("--listen=", options.listen_address,
             " is not loopback or a unix socket: serve TLS (--tls_cert, --tls_key) or pass "
             "--insecure to serve plaintext there anyway");
    return 2;
  }
  const std::string reflection = absl::GetFlag(FLAGS_reflection);
  if (reflection == "on") {
    options.reflection = frametree::server::ReflectionMode::kOn;
  } else if (reflection == "off") {
    options.reflection = frametree::server::ReflectionMode::kOff;
  } else if (reflection != "auto") {
    LogError("--reflection must be on, off or auto, got '", reflection, "'");
    return 2;
  }

  auto server = frametree::server::Server::Start(options);
  if (!server.ok()) {
    LogError(server.status().message());
    return 1;
  }
  LogInfo("store: ", (*server)->service().store().Describe(), ", revision ",
          (*server)->service().tree().revision());
  LogInfo("auth: ", (*server)->authorizer().Summary());
  LogInfo("frametree-server listening on ", options.listen_address,
          (*server)->port() != 0 ? absl::StrCat(" (port ", (*server)->port(), ")") : "",
          options.tls.enabled() ? (options.tls.client_ca_file.empty() ? " with TLS" : " with mTLS")
                                : " in plaintext");

  // The signal thread: SIGTERM/SIGINT stop the server gracefully; SIGHUP reloads the auth
  // file (connections and calls in flight are kept). Signals are blocked in every thread (see
  // main), so only sigwait() sees them; Shutdown() is never called from a handler.
  std::thread signals([&server] {
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGHUP);
    while (true) {
      int sig = 0;
      sigwait(&set, &sig);
      if (sig == SIGHUP) {
        if (absl::Status s = (*server)->ReloadAuth(); s.ok()) {
          LogInfo("SIGHUP: auth reloaded: ", (*server)->authorizer().Summary());
        } else {
          LogError("SIGHUP: auth file not reloaded, the previous one stays in force: ",
                   s.message());
        }
        continue;
      }
      LogInfo("received ", sig == SIGTERM ? "SIGTERM" : "SIGINT", ": shutting down (grace ",
              absl::FormatDuration(absl::GetFlag(FLAGS_shutdown_grace)), ")");
      (*server)->Shutdown(absl::GetFlag(FLAGS_shutdown_grace));
      return;
    }
  });
  (*server)->Wait();
  signals.join();
  LogInfo("frametree-server stopped");
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  // Debian builds Abseil without NDEBUG, which leaves absl::Mutex's deadlock detection on: every
  // lock in the process, gRPC's included, then takes one global spin lock and updates a graph
  // of lock orders, a large share of every call's cost (BENCHMARKS.md). It is a debugging aid
  // (the tests that link the library keep it); the server turns it off before any thread starts.
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);

  // Block the stop signals before any gRPC thread exists, so every thread inherits the mask.
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);

  // --help lists this program's own flags (abseil's default filter matches on the binary name).
  absl::FlagsUsageConfig usage_config;
  usage_config.contains_help_flags = [](absl::string_view file) {
    return !absl::StrContains(file, "absl/");
  };
  usage_config.contains_helpshort_flags = usage_config.contains_help_flags;
  absl::SetFlagsUsageConfig(usage_config);
  absl::SetProgramUsageMessage(
      "a shared tree of coordinate frames over gRPC.\n"
      "Usage: frametree-server [--listen=127.0.0.1:50051] [flags]\n"
      "Every flag can also come from the environment with --fromenv=NAME,... or "
      "--tryfromenv=NAME,... (variable FLAGS_NAME).");
  frametree::server::LimitProtobufLogs();
  std::vector<char*> positional = absl::ParseCommandLine(argc, argv);
  if (positional.size() > 1) {
    std::fprintf(stderr, "frametree-server: unexpected argument '%s' (see --help)\n",
                 positional[1]);
    return 2;
  }
  return Run();
}
