// The scale workload (BENCHMARKS.md, "Scale"): for each tree size N, a frametree-server of its
// own (SQLite store in a temporary directory, loopback) loaded with N static frames, stopped,
// restarted, read whole and probed with single-frame calls; every figure timed client-side.
#include <grpcpp/grpcpp.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "bench/load/chain.h"
#include "bench/load/clock.h"
#include "bench/load/flags.h"
#include "bench/load/scale_tree.h"
#include "bench/load/server_process.h"
#include "bench/load/workloads.h"
#include "client/client.h"

namespace frametree::load {
namespace {

double Seconds(int64_t ns) { return static_cast<double>(ns) * 1e-9; }
std::chrono::system_clock::time_point DeadlineIn(absl::Duration d) {
  return std::chrono::system_clock::now() + absl::ToChronoNanoseconds(d);
}

// A channel without message size limits (the replies measured may exceed any default).
std::shared_ptr<grpc::Channel> Unlimited(int port) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(-1);
  args.SetMaxSendMessageSize(-1);
  return grpc::CreateCustomChannel(absl::StrCat("127.0.0.1:", port),
                                   grpc::InsecureChannelCredentials(), args);
}

absl::Status Failed(absl::string_view what, const grpc::Status& s) {
  return absl::Status(static_cast<absl::StatusCode>(s.error_code()),
                      absl::StrCat(what, ": ", s.error_message()));
}

// What one run has measured so far, and the first error that ended it.
struct Run {
  json figures = json::object();
  absl::Status status;
  bool ok() const { return status.ok(); }
  void Fail(absl::Status s) {
    if (status.ok()) status = std::move(s);
  }
};

// Memory is read --scale_settle after the phase it follows: the server's memory trimmer
// (server/memory_trim.h) returns free heap to the system once a second, and the figure should
// count what the server holds, not what it has freed and not returned yet.
void RecordMemory(Run& run, const ServerProcess& server, const std::string& prefix) {
  absl::SleepFor(absl::GetFlag(FLAGS_scale_settle));
  absl::StatusOr<Memory> m = ReadMemory(server.pid());
  if (!m.ok()) return run.Fail(m.status());
  run.figures[prefix + "_rss_bytes"] = m->rss_bytes;
  run.figures[prefix + "_hwm_bytes"] = m->hwm_bytes;
}

// p50/p99/max of `ns` as <prefix>_p50_us, ...
void RecordLatencies(Run& run, std::vector<int64_t> ns, const std::string& prefix) {
  run.figures[prefix + "_calls"] = ns.size();
  run.figures[prefix + "_p50_us"] = Percentile(ns, 0.50) * 1e-3;
  run.figures[prefix + "_p99_us"] = Percentile(ns, 0.99) * 1e-3;
  run.figures[prefix + "_max_us"] =
      ns.empty() ? 0.0 : static_cast<double>(*std::max_element(ns.begin(), ns.end())) * 1e-3;
}

// The tree in PutFrames batches of --scale_batch, one call at a time.
void Load(Run& run, ft::FrameTree::Stub* stub, const ScaleTree& tree, absl::Duration timeout) {
  const int batch = std::max(1, absl::GetFlag(FLAGS_scale_batch));
  const int64_t t0 = NowNs();
  int batches = 0;
  for (int64_t first = 0; first < tree.frames(); first += batch) {
    ft::PutFramesRequest request;
    tree.AddUpserts(first, std::min<int64_t>(tree.frames(), first + batch), &request);
    grpc::ClientContext context;
    context.set_deadline(DeadlineIn(timeout) - std::chrono::nanoseconds(NowNs() - t0));
    ft::PutFramesResponse response;
    if (grpc::Status s = stub->PutFrames(&context, request, &response); !s.ok()) {
      return run.Fail(Failed(absl::StrCat("PutFrames of frames ", first, ".."), s));
    }
    ++batches;
  }
  const int64_t ns = NowNs() - t0;
  run.figures["load_s"] = Seconds(ns);
  run.figures["load_frames_per_s"] = static_cast<double>(tree.frames()) / Seconds(ns);
  run.figures["load_batches"] = batches;
}

// --scale_writes single-sample PutFrames of the probe frame, then --scale_lookups Lookups of
// leaves in world, one call at a time, each timed.
void Probe(Run& run, ft::FrameTree::Stub* stub, const ScaleTree& tree, const std::string& phase) {
  std::vector<int64_t> ns;
  for (int i = 0; i < absl::GetFlag(FLAGS_scale_writes); ++i) {
    ft::PutFramesRequest request;
    AddSampleUpsert(&request, ScaleTree::kProbe, "world", 1e-3 * i);
    grpc::ClientContext context;
    context.set_deadline(DeadlineIn(absl::Seconds(30)));
    ft::PutFramesResponse response;
    const int64_t t0 = NowNs();
    if (grpc::Status s = stub->PutFrames(&context, request, &response); !s.ok()) {
      return run.Fail(Failed("single-frame PutFrames", s));
    }
    ns.push_back(NowNs() - t0);
  }
  RecordLatencies(run, ns, "write_" + phase);
  ns.clear();
  for (int i = 0; i < absl::GetFlag(FLAGS_scale_lookups); ++i) {
    ft::LookupRequest request;
    request.set_target_frame("world");
    request.set_source_frame(tree.LeafName(i));
    request.set_mode(ft::TIME_MODE_LATEST);
    grpc::ClientContext context;
    context.set_deadline(DeadlineIn(absl::Seconds(30)));
    ft::LookupResponse response;
    const int64_t t0 = NowNs();
    if (grpc::Status s = stub->Lookup(&context, request, &response); !s.ok()) {
      return run.Fail(Failed(absl::StrCat("Lookup world <- ", tree.LeafName(i)), s));
    }
    ns.push_back(NowNs() - t0);
  }
  RecordLatencies(run, ns, "lookup_" + phase);
}

// The whole tree through ListFrames, following next_page_token while it is set (a server
// without pages answers in one reply); every page must read one revision, and the listing
// must hold every frame.
void List(Run& run, ft::FrameTree::Stub* stub, const ScaleTree& tree, absl::Duration timeout) {
  const int64_t t0 = NowNs();
  ft::ListFramesRequest request;
  int64_t frames = 0, pages = 0, bytes = 0, largest = 0, revision = 0;
  do {
    grpc::ClientContext context;
    context.set_deadline(DeadlineIn(timeout) - std::chrono::nanoseconds(NowNs() - t0));
    ft::ListFramesResponse page;
    if (grpc::Status s = stub->ListFrames(&context, request, &page); !s.ok()) {
      return run.Fail(Failed(absl::StrCat("ListFrames page ", pages + 1), s));
    }
    if (pages > 0 && page.revision() != revision) {
      return run.Fail(
          absl::InternalError(absl::StrCat("ListFrames page ", pages + 1, " read revision ",
                                           page.revision(), ", page 1 ", revision)));
    }
    revision = page.revision();
    ++pages;
    frames += page.frames_size();
    const int64_t size = static_cast<int64_t>(page.ByteSizeLong());
    bytes += size;
    largest = std::max(largest, size);
    request.set_page_token(page.next_page_token());
  } while (!request.page_token().empty());
  const int64_t ns = NowNs() - t0;
  if (frames != tree.frames()) {
    return run.Fail(absl::InternalError(
        absl::StrCat("ListFrames listed ", frames, " frames of ", tree.frames())));
  }
  run.figures["list_s"] = Seconds(ns);
  run.figures["list_pages"] = pages;
  run.figures["list_bytes"] = bytes;
  run.figures["list_largest_reply_bytes"] = largest;
}

// The same listing through frametree::Client::ListFrames (core types, the client's paging).
void ClientList(Run& run, const std::shared_ptr<grpc::Channel>& channel, const ScaleTree& tree,
                absl::Duration timeout) {
  ClientOptions options;
  options.retry = RetryPolicy::None();
  std::unique_ptr<Client> client = Client::FromChannel(channel, options);
  const int64_t t0 = NowNs();
  absl::StatusOr<FrameList> list = client->ListFrames("", 0, CallOptions::Timeout(timeout));
  const int64_t ns = NowNs() - t0;
  if (!list.ok()) return run.Fail(list.status());
  if (static_cast<int64_t>(list->frames.size()) != tree.frames()) {
    return run.Fail(absl::InternalError(
        absl::StrCat("Client::ListFrames listed ", list->frames.size(), " of ", tree.frames())));
  }
  run.figures["client_list_s"] = Seconds(ns);
}

// WatchTree from revision 0 until its snapshot is whole: the event with snapshot_complete, or
// (a server that sends the snapshot as one event without it) once every frame has come.
void WatchSnapshot(Run& run, ft::FrameTree::Stub* stub, const ScaleTree& tree,
                   absl::Duration timeout) {
  grpc::ClientContext context;
  context.set_deadline(DeadlineIn(timeout));
  ft::WatchTreeRequest request;
  request.set_start_after_revision(0);
  const int64_t t0 = NowNs();
  std::unique_ptr<grpc::ClientReader<ft::WatchTreeEvent>> reader =
      stub->WatchTree(&context, request);
  ft::WatchTreeEvent event;
  int64_t frames = 0, events = 0, largest = 0, first_ns = 0, done_ns = 0;
  while (reader->Read(&event)) {
    if (events == 0) first_ns = NowNs() - t0;
    if (!event.snapshot()) break;  // past the snapshot
    ++events;
    frames += event.changes_size();
    largest = std::max(largest, static_cast<int64_t>(event.ByteSizeLong()));
    if (event.snapshot_complete() || frames >= tree.frames()) {
      done_ns = NowNs() - t0;
      break;
    }
  }
  context.TryCancel();
  const grpc::Status s = reader->Finish();
  if (done_ns == 0) {
    return run.Fail(
        s.ok() || s.error_code() == grpc::StatusCode::CANCELLED
            ? absl::InternalError(absl::StrCat("WatchTree snapshot ended after ", frames, " of ",
                                               tree.frames(), " frames"))
            : Failed("WatchTree", s));
  }
  if (frames != tree.frames()) {
    return run.Fail(absl::InternalError(
        absl::StrCat("WatchTree snapshot held ", frames, " frames of ", tree.frames())));
  }
  run.figures["watch_first_event_s"] = Seconds(first_ns);
  run.figures["watch_snapshot_s"] = Seconds(done_ns);
  run.figures["watch_snapshot_events"] = events;
  run.figures["watch_largest_event_bytes"] = largest;
}

// The same listing through a stock Python grpcio client with its default 4 MiB receive limit
// (--scale_grpcio_list, a script that prints one JSON line).
void GrpcioList(Run& run, int port, const ScaleTree& tree, absl::Duration timeout) {
  const std::string script = absl::GetFlag(FLAGS_scale_grpcio_list);
  if (script.find('\'') != std::string::npos) {
    return run.Fail(absl::InvalidArgumentError("--scale_grpcio_list: a path without quotes"));
  }
  // (stderr too: a failure's traceback is the error's text.)
  const std::string command = absl::StrCat(
      "/usr/bin/python3 '", script, "' --address=127.0.0.1:", port, " --frames=", tree.frames(),
      " --timeout=", absl::ToDoubleSeconds(timeout), " 2>&1");
  FILE* out = popen(command.c_str(), "r");
  if (out == nullptr) return run.Fail(absl::InternalError("cannot start " + command));
  std::string text;
  char buffer[4096];
  while (std::fgets(buffer, sizeof buffer, out) != nullptr) text += buffer;
  const int status = pclose(out);
  const int rc = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  // The result is the last line.
  const size_t last = text.find_last_of('\n', text.empty() ? 0 : text.size() - 2);
  json line = json::parse(last == std::string::npos ? text : text.substr(last + 1), nullptr,
                          /*allow_exceptions=*/false);
  if (rc != 0 || !line.is_object() || !line.contains("frames")) {
    return run.Fail(absl::InternalError(absl::StrCat(
        "grpcio listing failed (exit ", rc, "): ",
        line.is_object() && line.contains("error") ? line["error"].get<std::string>() : text)));
  }
  run.figures["grpcio_list_s"] = line["seconds"];
  run.figures["grpcio_list_frames"] = line["frames"];
  run.figures["grpcio_list_pages"] = line["pages"];
  run.figures["grpcio_largest_reply_bytes"] = line["largest_reply_bytes"];
}

int64_t FileBytes(const std::string& path) {
  struct stat st;
  return stat(path.c_str(), &st) == 0 ? static_cast<int64_t>(st.st_size) : 0;
}

std::vector<std::string> ServerArgs(const std::string& listen, const std::string& store) {
  std::vector<std::string> args = {"--listen=" + listen, "--store=" + store};
  for (absl::string_view f :
       absl::StrSplit(absl::GetFlag(FLAGS_scale_server_flags), ',', absl::SkipEmpty())) {
    args.emplace_back(f);
  }
  return args;
}

// One run at one size: a fresh server and store, every phase in turn; stops at the first error.
Run RunOnce(const ScaleTree& tree, const std::string& server_binary, const std::string& dir) {
  const absl::Duration timeout = absl::GetFlag(FLAGS_scale_timeout);
  const std::string store = dir + "/scale.db";
  Run run;
  auto phase = [&](const char* what) {
    std::fprintf(stderr, "scale n=%lld: %s\n", static_cast<long long>(tree.frames()), what);
  };
  ServerProcess server;
  if (absl::Status s =
          server.Start(server_binary, ServerArgs("127.0.0.1:0", store), dir + "/server-1.log");
      !s.ok()) {
    run.Fail(s);
    return run;
  }
  if (absl::Status s = server.WaitServing(0, timeout); !s.ok()) {
    run.Fail(s);
    return run;
  }
  run.figures["start_empty_s"] = Seconds(NowNs() - server.started_ns());
  const int port = server.port();
  {
    std::shared_ptr<grpc::Channel> channel = Unlimited(port);
    std::unique_ptr<ft::FrameTree::Stub> stub = ft::FrameTree::NewStub(channel);
    phase("load");
    Load(run, stub.get(), tree, timeout);
    if (run.ok()) RecordMemory(run, server, "load");
    run.figures["store_bytes"] = FileBytes(store) + FileBytes(store + "-wal");
    if (run.ok()) {
      phase("writes and lookups after the load");
      Probe(run, stub.get(), tree, "after_load");
    }
  }
  if (!run.ok()) return run;
  phase("stop, restart");
  int64_t t0 = NowNs();
  if (absl::Status s = server.Stop(timeout); !s.ok()) {
    run.Fail(s);
    return run;
  }
  run.figures["stop_s"] = Seconds(NowNs() - t0);
  if (absl::Status s =
          server.Start(server_binary, ServerArgs(absl::StrCat("127.0.0.1:", port), store),
                       dir + "/server-2.log");
      !s.ok()) {
    run.Fail(s);
    return run;
  }
  if (absl::Status s = server.WaitServing(port, timeout); !s.ok()) {
    run.Fail(s);
    return run;
  }
  run.figures["restart_s"] = Seconds(NowNs() - server.started_ns());
  RecordMemory(run, server, "restart");
  std::shared_ptr<grpc::Channel> channel = Unlimited(port);
  std::unique_ptr<ft::FrameTree::Stub> stub = ft::FrameTree::NewStub(channel);
  const std::pair<const char*, std::function<void()>> reads[] = {
      {"ListFrames", [&] { List(run, stub.get(), tree, timeout); }},
      {"Client::ListFrames", [&] { ClientList(run, channel, tree, timeout); }},
      {"grpcio ListFrames (default limits)",
       [&] {
         if (!absl::GetFlag(FLAGS_scale_grpcio_list).empty()) GrpcioList(run, port, tree, timeout);
       }},
      {"WatchTree snapshot", [&] { WatchSnapshot(run, stub.get(), tree, timeout); }},
      {"writes and lookups after the restart",
       [&] { Probe(run, stub.get(), tree, "after_restart"); }},
  };
  for (const auto& [what, read] : reads) {
    if (!run.ok()) break;
    phase(what);
    read();
  }
  if (absl::StatusOr<Memory> m = ReadMemory(server.pid()); m.ok()) {
    run.figures["end_hwm_bytes"] = m->hwm_bytes;
  }
  t0 = NowNs();
  if (absl::Status s = server.Stop(timeout); !s.ok()) {
    run.Fail(s);
  } else {
    run.figures["stop_after_restart_s"] = Seconds(NowNs() - t0);
  }
  return run;
}

std::vector<int64_t> ParseSizes(const std::string& list) {
  std::vector<int64_t> sizes;
  for (absl::string_view item : absl::StrSplit(list, ',', absl::SkipEmpty())) {
    double v = 0;
    if (!absl::SimpleAtod(item, &v) || v < ScaleTree::kMinFrames || v > 1e8 ||
        v != static_cast<double>(static_cast<int64_t>(v))) {
      std::fprintf(stderr, "--scale_sizes: '%s' is not a whole number of frames in %d..1e8\n",
                   std::string(item).c_str(), ScaleTree::kMinFrames);
      std::exit(2);
    }
    sizes.push_back(static_cast<int64_t>(v));
  }
  return sizes;
}

// The server beside this binary (both land at the top of the build directory).
std::string DefaultServer() {
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe");
  return (self.parent_path() / "frametree-server").string();
}

// The median of each figure over the runs that have it.
json Medians(const std::vector<json>& runs) {
  json out = json::object();
  if (runs.empty()) return out;
  for (const auto& [key, value] : runs.front().items()) {
    if (!value.is_number()) continue;
    std::vector<double> v;
    for (const json& r : runs) {
      if (r.contains(key) && r[key].is_number()) v.push_back(r[key].get<double>());
    }
    out[key] = MedianOf(v);
  }
  return out;
}

}  // namespace

json ScaleWorkload() {
  std::string server = absl::GetFlag(FLAGS_scale_server);
  if (server.empty()) server = DefaultServer();
  std::string parent = absl::GetFlag(FLAGS_scale_dir);
  if (parent.empty()) parent = std::filesystem::temp_directory_path().string();
  const int repeats = std::max(1, absl::GetFlag(FLAGS_repeats));
  json rows = json::array();
  for (int64_t n : ParseSizes(absl::GetFlag(FLAGS_scale_sizes))) {
    const ScaleTree tree(n);
    std::vector<json> ok;
    json each = json::array();
    json errors = json::array();
    for (int r = 0; r < repeats; ++r) {
      std::string dir = parent + "/frametree-scale.XXXXXX";
      if (mkdtemp(dir.data()) == nullptr) {
        std::fprintf(stderr, "frametree-load: cannot make a directory in %s\n", parent.c_str());
        std::exit(1);
      }
      Run run = RunOnce(tree, server, dir);
      std::error_code ignored;
      std::filesystem::remove_all(dir, ignored);
      each.push_back(run.figures);
      if (!run.ok()) {
        const std::string error = run.status.ToString();
        std::fprintf(stderr, "scale n=%lld repeat %d failed: %s\n", static_cast<long long>(n),
                     r + 1, error.c_str());
        errors.push_back(error);
        break;  // the next repeats would fail alike; the bound on the run's time holds
      }
      ok.push_back(run.figures);
      std::fprintf(stderr,
                   "scale n=%lld: load %.2f s, restart %.2f s, RSS %.0f / %.0f MB, list %.2f s, "
                   "write p99 %.0f / %.0f us, lookup p99 %.0f us\n",
                   static_cast<long long>(n), run.figures["load_s"].get<double>(),
                   run.figures["restart_s"].get<double>(),
                   run.figures["load_rss_bytes"].get<double>() * 1e-6,
                   run.figures["restart_rss_bytes"].get<double>() * 1e-6,
                   run.figures["list_s"].get<double>(),
                   run.figures["write_after_load_p99_us"].get<double>(),
                   run.figures["write_after_restart_p99_us"].get<double>(),
                   run.figures["lookup_after_restart_p99_us"].get<double>());
    }
    rows.push_back({{"frames", n},
                    {"groups", tree.groups()},
                    {"repeats_ok", ok.size()},
                    {"median", Medians(ok)},
                    {"each_repeat", each},
                    {"errors", errors}});
  }
  return {{"server", server},
          {"server_flags", absl::GetFlag(FLAGS_scale_server_flags)},
          {"batch", absl::GetFlag(FLAGS_scale_batch)},
          {"writes", absl::GetFlag(FLAGS_scale_writes)},
          {"lookups", absl::GetFlag(FLAGS_scale_lookups)},
          {"settle_s", absl::ToDoubleSeconds(absl::GetFlag(FLAGS_scale_settle))},
          {"repeats", repeats},
          {"rows", rows}};
}

}  // namespace frametree::load
