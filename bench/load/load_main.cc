// frametree-load: drives a running frametree-server with the workloads of BENCHMARKS.md and
// measures, in the same run, an echo server (bench/load/echo.proto, started as a child process
// with the server's gRPC settings) doing the same transport work. Every service figure is
// reported beside its echo baseline, as a ratio, with p50/p99 latencies, as one JSON document.
//
//   frametree-load --target=127.0.0.1:PORT [--durable_target=127.0.0.1:PORT2] --out=FILE
//   frametree-load --workloads=scale [--scale_sizes=1e4,1e5,1e6] --out=FILE
//     (the scale workload starts servers of its own: no --target, no echo server)
//
// Roles (internal): --role=echo_server (the baseline server; prints "PORT n", exits on stdin
// EOF) and --role=mixed_child (one client process of the mixed run; prints one JSON line).
#include <grpcpp/grpcpp.h>

#include <condition_variable>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <set>
#include <sstream>
#include <string>
#include <utility>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "bench/load/calls.h"
#include "bench/load/chain.h"
#include "bench/load/child_process.h"
#include "bench/load/echo_server.h"
#include "bench/load/flags.h"
#include "bench/load/workloads.h"

ABSL_FLAG(std::string, role, "client", "client | echo_server | mixed_child (internal)");
ABSL_FLAG(std::string, target, "", "frametree-server to drive (host:port), e.g. --store=memory");
ABSL_FLAG(std::string, durable_target, "",
          "Optional second frametree-server with a durable (SQLite) store: the durable-write "
          "workloads run against --target and this one, side by side.");
ABSL_FLAG(std::string, echo, "", "Use this running echo server instead of starting one.");
ABSL_FLAG(std::string, out, "", "Write the JSON results here (default: stdout).");
ABSL_FLAG(std::string, workloads, "lookup,batch,apply,put,watch,mirror,mixed,durable,tls",
          "Comma-separated workloads to run; 'scale' (not in the default list) runs alone.");
ABSL_FLAG(absl::Duration, duration, absl::Seconds(2), "Measured time of each run.");
ABSL_FLAG(absl::Duration, warmup, absl::Milliseconds(300), "Unmeasured time before each run.");
ABSL_FLAG(int, repeats, 3,
          "Alternating service/baseline repeats of each paired, fan-out and durable run "
          "(median kept).");
ABSL_FLAG(double, put_rate, 2000, "PutFrames calls/s of the target-rate run.");
ABSL_FLAG(int, put_batch, 10, "Frame updates per PutFrames call of the target-rate run.");
ABSL_FLAG(int, watch_streams, 100, "WatchTransform streams of the fan-out run.");
ABSL_FLAG(double, watch_rate, 200, "Commits/s on the watched path during the fan-out run.");
ABSL_FLAG(int, watch_connections, 4,
          "Connections the fan-out run's streams are spread over (round robin), on each side.");
ABSL_FLAG(int, watch_fanout_threads, 1,
          "The echo server's fan-out threads for Echo.Publish (whole connections per thread), as "
          "frametree-server's --watch_fanout_threads: give both the same value.");
ABSL_FLAG(int, mixed_processes, 2, "Client processes of the mixed read/write run.");
ABSL_FLAG(int, mixed_in_flight, 8, "Lookups in flight per mixed client process.");
ABSL_FLAG(double, mixed_write_rate, 500, "PutFrames calls/s per mixed client process.");
ABSL_FLAG(int, apply_points, 100000, "Points per Apply call.");
ABSL_FLAG(int, batch_lookups, 1000, "Lookups per LookupBatch call.");
ABSL_FLAG(std::string, durable_cases, "4x100,16x1",
          "The durable workload's runs, comma-separated WRITERSxUPDATES_PER_CALL.");
ABSL_FLAG(std::string, durable_echo_dir, "",
          "A directory on the durable server's file system (e.g. its store's): the durable "
          "workload then also runs the echo server's Append, answered at once and answered after "
          "a group fdatasync of a log file made there, with requests of the same size.");
// echo_server only.
ABSL_FLAG(std::string, echo_log_dir, "", "echo_server: where Append(sync) keeps its log file.");
// mixed_child only.
ABSL_FLAG(std::string, mixed_kind, "service", "mixed_child: 'service' or 'echo'");
ABSL_FLAG(std::string, tls_target, "",
          "A TLS frametree-server (--store=memory) for the 'tls' workload: its unary Lookup "
          "against --target's plaintext Lookup.");
ABSL_FLAG(std::string, tls_ca, "", "PEM CA that signed --tls_target's certificate.");
ABSL_FLAG(std::string, tls_server_name, "localhost", "The name in --tls_target's certificate.");
ABSL_FLAG(int, mixed_index, 0, "mixed_child: this process's index (its own frames).");
// scale only (scale_workload.cc).
ABSL_FLAG(std::string, scale_sizes, "1e4,1e5,1e6",
          "scale: the tree sizes, frames in all (world, N/100 groups, their leaves), each run "
          "--repeats times on a fresh server and store.");
ABSL_FLAG(std::string, scale_server, "",
          "scale: the frametree-server binary (default: the one beside frametree-load).");
ABSL_FLAG(std::string, scale_server_flags, "",
          "scale: extra frametree-server flags, comma-separated (e.g. --retained_revisions=8).");
ABSL_FLAG(std::string, scale_dir, "",
          "scale: where each run's store directory is made (default: $TMPDIR or /tmp).");
ABSL_FLAG(int, scale_batch, 10000, "scale: frames per PutFrames call of the load.");
ABSL_FLAG(int, scale_writes, 400, "scale: single-frame PutFrames timed after load and restart.");
ABSL_FLAG(int, scale_lookups, 2000, "scale: leaf-to-world Lookups timed after load and restart.");
ABSL_FLAG(absl::Duration, scale_settle, absl::Seconds(2),
          "scale: how long after the load and after SERVING the server's memory is read (its "
          "trimmer returns freed heap once a second).");
ABSL_FLAG(std::string, scale_grpcio_list, "",
          "scale: a Python script (bench/load/grpcio_list.py) run with /usr/bin/python3 after the "
          "restart to list the tree through a stock grpcio channel with default limits; empty: "
          "skipped.");
ABSL_FLAG(absl::Duration, scale_timeout, absl::Seconds(300),
          "scale: the bound of each phase (start, load, stop, restart, list, watch); a phase "
          "that overruns ends that size's runs with an error.");
ABSL_FLAG(std::string, baseline_target, "",
          "A second frametree-server for the 'lookup_pair' workload: the same unary Lookup on "
          "--target and on this one, alternating (e.g. a replica against --store=memory).");

namespace frametree::load {
namespace {

// gRPC 1.51 (without a background poller) runs callback-API completions on a process-wide
// queue whose threads go when the last channel that made a callback call is destroyed; a
// workload that destroys all of its channels (Writers) and makes new ones races that teardown.
// One callback call on a channel that lives for the whole run keeps the queue up until exit.
void PinCallbackQueue(ft::FrameTree::Stub* stub) {
  grpc::ClientContext context;
  ft::GetStatsRequest request;
  ft::GetStatsResponse response;
  std::mutex mu;
  std::condition_variable cv;
  bool done = false;
  stub->async()->GetStats(&context, &request, &response, [&](grpc::Status) {
    std::lock_guard<std::mutex> lock(mu);
    done = true;
    cv.notify_all();
  });
  std::unique_lock<std::mutex> lock(mu);
  cv.wait(lock, [&] { return done; });
}

int WriteOut(const json& out) {
  const std::string path = absl::GetFlag(FLAGS_out);
  if (path.empty()) {
    std::printf("%s\n", out.dump(2).c_str());
  } else {
    std::ofstream(path) << out.dump(2) << "\n";
  }
  return 0;
}

int RunClient() {
  if (absl::GetFlag(FLAGS_workloads) == "scale") {
    return WriteOut({{"tool", "frametree-load"}, {"scale", ScaleWorkload()}});
  }
  Env env;
  env.target = absl::GetFlag(FLAGS_target);
  env.durable_target = absl::GetFlag(FLAGS_durable_target);
  if (env.target.empty()) {
    std::fprintf(stderr, "frametree-load: --target=HOST:PORT is required\n");
    return 2;
  }
  Child echo_child;
  env.echo = absl::GetFlag(FLAGS_echo);
  if (env.echo.empty()) {
    echo_child =
        Spawn({"--role=echo_server",
               absl::StrCat("--watch_fanout_threads=", absl::GetFlag(FLAGS_watch_fanout_threads)),
               "--echo_log_dir=" + absl::GetFlag(FLAGS_durable_echo_dir)});
    const std::string line = ReadLine(echo_child.out);
    int port = 0;
    if (std::sscanf(line.c_str(), "PORT %d", &port) != 1 || port <= 0) {
      std::fprintf(stderr, "frametree-load: echo server did not start ('%s')\n", line.c_str());
      return 1;
    }
    env.echo = absl::StrCat("127.0.0.1:", port);
  }
  env.service_channel = Connect(env.target, 0);
  env.echo_channel = Connect(env.echo, 0);
  env.service = ft::FrameTree::NewStub(env.service_channel);
  env.echo_stub = fb::Echo::NewStub(env.echo_channel);
  SetUpTree(env.service.get());
  PinCallbackQueue(env.service.get());
  env.tls_target = absl::GetFlag(FLAGS_tls_target);
  if (!env.tls_target.empty()) {
    std::ifstream ca_file(absl::GetFlag(FLAGS_tls_ca));
    std::stringstream ca;
    ca << ca_file.rdbuf();
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = ca.str();
    env.tls_service = ft::FrameTree::NewStub(Connect(env.tls_target, 0, grpc::SslCredentials(ssl),
                                                     absl::GetFlag(FLAGS_tls_server_name)));
    SetUpTree(env.tls_service.get());
  }
  if (const std::string baseline = absl::GetFlag(FLAGS_baseline_target); !baseline.empty()) {
    env.baseline_service = ft::FrameTree::NewStub(Connect(baseline, 0));
    SetUpTree(env.baseline_service.get());
  }
  if (!env.durable_target.empty()) {
    auto durable = ft::FrameTree::NewStub(Connect(env.durable_target, 0));
    SetUpTree(durable.get());
  }

  json out;
  out["tool"] = "frametree-load";
  out["target"] = env.target;
  out["durable_target"] = env.durable_target;
  out["duration_s"] = absl::ToDoubleSeconds(absl::GetFlag(FLAGS_duration));
  out["chain_depth"] = kChainDepth;
  std::set<std::string> workloads;
  for (absl::string_view w : absl::StrSplit(absl::GetFlag(FLAGS_workloads), ',')) {
    workloads.insert(std::string(w));
  }
  const std::pair<const char*, json (*)(Env&)> all[] = {
      {"lookup", &LookupWorkload}, {"batch", &BatchWorkload},
      {"apply", &ApplyWorkload},   {"put", &PutWorkload},
      {"watch", &WatchWorkload},   {"mirror", &MirrorWorkload},
      {"mixed", &MixedWorkload},   {"durable", &DurableWorkload},
      {"tls", &TlsWorkload},       {"lookup_pair", &LookupPairWorkload}};
  if (workloads.count("scale") != 0) {
    std::fprintf(stderr, "frametree-load: run the scale workload alone (--workloads=scale)\n");
    return 2;
  }
  if (workloads.count("lookup_pair") != 0 && env.baseline_service == nullptr) {
    std::fprintf(stderr, "frametree-load: the lookup_pair workload needs --baseline_target\n");
    return 2;
  }
  for (const auto& [name, run] : all) {
    if (workloads.count(name) != 0) out[name] = run(env);
  }
  if (echo_child.pid > 0) Reap(echo_child);
  return WriteOut(out);
}

}  // namespace
}  // namespace frametree::load

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  // As in frametree-server (server_main.cc): gRPC's own absl::Mutex locks skip Debian's
  // deadlock detector, in the client and in the echo server alike.
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  const std::string role = absl::GetFlag(FLAGS_role);
  if (role == "echo_server") {
    return frametree::load::RunEchoServer(absl::GetFlag(FLAGS_watch_fanout_threads),
                                          absl::GetFlag(FLAGS_echo_log_dir));
  }
  if (role == "mixed_child") return frametree::load::RunMixedChild();
  return frametree::load::RunClient();
}
