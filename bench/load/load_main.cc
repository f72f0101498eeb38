// frametree-load: drives a running frametree-server with the workloads of BENCHMARKS.md and
// measures, in the same run, an echo server (bench/load/echo.proto, started as a child process
// with the server's gRPC settings) doing the same transport work. Every service figure is
// reported beside its echo baseline, as a ratio, with p50/p99 latencies, as one JSON document.
//
//   frametree-load --target=127.0.0.1:PORT [--durable_target=127.0.0.1:PORT2] --out=FILE
//
// Roles (internal): --role=echo_server (the baseline server; prints "PORT n", exits on stdin
// EOF) and --role=mixed_child (one client process of the mixed run; prints one JSON line).
#include <fcntl.h>
#include <grpcpp/grpcpp.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <deque>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "bench/load/echo.grpc.pb.h"
#include "frametree/v1/frametree.grpc.pb.h"
#include "server/fan_out_pool.h"

ABSL_FLAG(std::string, role, "client", "client | echo_server | mixed_child (internal)");
ABSL_FLAG(std::string, target, "", "frametree-server to drive (host:port), e.g. --store=memory");
ABSL_FLAG(std::string, durable_target, "",
          "Optional second frametree-server with a durable (SQLite) store: the durable-write "
          "workloads run against --target and this one, side by side.");
ABSL_FLAG(std::string, echo, "", "Use this running echo server instead of starting one.");
ABSL_FLAG(std::string, out, "", "Write the JSON results here (default: stdout).");
ABSL_FLAG(std::string, workloads, "lookup,batch,apply,put,watch,mixed,durable,tls",
          "Comma-separated workloads to run.");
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
ABSL_FLAG(std::string, baseline_target, "",
          "A second frametree-server for the 'lookup_pair' workload: the same unary Lookup on "
          "--target and on this one, alternating (e.g. a replica against --store=memory).");

namespace {

namespace fb = frametree::bench;
namespace ft = frametree::v1;

using Clock = std::chrono::steady_clock;
using json = nlohmann::json;

int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}
int64_t WallNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}
void SleepUntilNs(int64_t t) {
  std::this_thread::sleep_until(Clock::time_point(std::chrono::nanoseconds(t)));
}

constexpr int kChainDepth = 8;  // world <- link_1 <- ... <- link_8

// ---------------------------------------------------------------------------------------------
// Recording

double Percentile(std::vector<int64_t>& v, double q) {
  if (v.empty()) return 0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return static_cast<double>(v[k]);
}

// Latencies and counts of the calls that complete inside [begin, end) (or, with `by_start`,
// that were started, i.e. scheduled, inside it: the open loop).
class Recorder {
 public:
  Recorder(int64_t begin_ns, int64_t end_ns, bool by_start = false)
      : begin_(begin_ns), end_(end_ns), by_start_(by_start) {}
  void Record(int64_t start_ns, int64_t end_ns, const grpc::Status& status) {
    const int64_t t = by_start_ ? start_ns : end_ns;
    if (t < begin_ || t >= end_) return;
    std::lock_guard<std::mutex> lock(mu_);
    if (!status.ok()) {
      ++errors_;
      if (first_error_.empty()) {
        first_error_ = absl::StrCat(status.error_code(), ": ", status.error_message());
      }
      return;
    }
    latencies_.push_back(end_ns - start_ns);
  }
  int64_t end_ns() const { return end_; }
  // calls/s, items/s (items_per_call each), p50/p99/max in µs, errors.
  json Summary(double items_per_call = 1) {
    std::lock_guard<std::mutex> lock(mu_);
    const double seconds = static_cast<double>(end_ - begin_) * 1e-9;
    json j;
    j["calls"] = latencies_.size();
    j["calls_per_s"] = static_cast<double>(latencies_.size()) / seconds;
    j["items_per_s"] = static_cast<double>(latencies_.size()) * items_per_call / seconds;
    j["p50_us"] = Percentile(latencies_, 0.50) * 1e-3;
    j["p90_us"] = Percentile(latencies_, 0.90) * 1e-3;
    j["p99_us"] = Percentile(latencies_, 0.99) * 1e-3;
    j["max_us"] =
        latencies_.empty()
            ? 0.0
            : static_cast<double>(*std::max_element(latencies_.begin(), latencies_.end())) * 1e-3;
    j["errors"] = errors_;
    if (!first_error_.empty()) j["first_error"] = first_error_;
    return j;
  }

 private:
  const int64_t begin_, end_;
  const bool by_start_;
  std::mutex mu_;
  std::vector<int64_t> latencies_;
  int64_t errors_ = 0;
  std::string first_error_;
};

struct Window {
  int64_t begin, end;
};
Window NextWindow() {
  const int64_t begin = NowNs() + absl::ToInt64Nanoseconds(absl::GetFlag(FLAGS_warmup));
  return {begin, begin + absl::ToInt64Nanoseconds(absl::GetFlag(FLAGS_duration))};
}

// Starts one call; calls `done` exactly once when it completes.
using Issue = std::function<void(std::function<void(const grpc::Status&)>)>;

// Keeps `in_flight` calls outstanding until the recorder's window ends (closed loop).
class ClosedLoop {
 public:
  ClosedLoop(Issue issue, Recorder* recorder) : issue_(std::move(issue)), recorder_(recorder) {}
  void Start(int in_flight) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      live_ += in_flight;
    }
    for (int i = 0; i < in_flight; ++i) Launch();
  }
  void Wait() {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [this] { return live_ == 0; });
  }

 private:
  void Launch() {
    const int64_t start = NowNs();
    issue_([this, start](const grpc::Status& status) {
      const int64_t now = NowNs();
      recorder_->Record(start, now, status);
      if (!status.ok()) failures_.fetch_add(1);
      if (now < recorder_->end_ns() && failures_.load() < 1000) {
        Launch();
      } else {
        std::lock_guard<std::mutex> lock(mu_);
        if (--live_ == 0) cv_.notify_all();
      }
    });
  }
  Issue issue_;
  Recorder* recorder_;
  std::atomic<int> failures_{0};
  std::mutex mu_;
  std::condition_variable cv_;
  int live_ = 0;
};

json RunClosed(int in_flight, const Issue& issue, double items_per_call = 1) {
  const Window w = NextWindow();
  Recorder recorder(w.begin, w.end);
  ClosedLoop loop(issue, &recorder);
  loop.Start(in_flight);
  loop.Wait();
  json j = recorder.Summary(items_per_call);
  j["in_flight"] = in_flight;
  return j;
}

// Issues calls at `rate`/s (open loop); latency counts from the scheduled send time, so a
// server that falls behind shows it. More than `max_outstanding` in flight: the call is skipped
// and counted.
json RunOpenLoop(double rate, const Issue& issue, int max_outstanding = 512,
                 double items_per_call = 1) {
  const Window w = NextWindow();
  Recorder recorder(w.begin, w.end, /*by_start=*/true);
  std::atomic<int> outstanding{0};
  std::mutex mu;
  std::condition_variable cv;
  int64_t skipped = 0;
  const int64_t t0 = NowNs();
  const double period_ns = 1e9 / rate;
  for (int64_t i = 0;; ++i) {
    const int64_t due = t0 + static_cast<int64_t>(static_cast<double>(i) * period_ns);
    if (due >= w.end) break;
    SleepUntilNs(due);
    if (outstanding.load() >= max_outstanding) {
      if (due >= w.begin) ++skipped;
      continue;
    }
    outstanding.fetch_add(1);
    issue([&, due](const grpc::Status& status) {
      recorder.Record(due, NowNs(), status);
      std::lock_guard<std::mutex> lock(mu);
      if (outstanding.fetch_sub(1) == 1) cv.notify_all();
    });
  }
  {
    std::unique_lock<std::mutex> lock(mu);
    cv.wait(lock, [&] { return outstanding.load() == 0; });
  }
  json j = recorder.Summary(items_per_call);
  j["target_calls_per_s"] = rate;
  j["skipped"] = skipped;
  return j;
}

// ---------------------------------------------------------------------------------------------
// Channels and calls

std::shared_ptr<grpc::Channel> Connect(
    const std::string& address, int id,
    std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials(),
    const std::string& server_name = "") {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(-1);
  args.SetMaxSendMessageSize(-1);
  // A distinct argument makes a distinct connection (gRPC shares subchannels otherwise).
  args.SetInt("frametree.bench.connection", id);
  if (!server_name.empty()) args.SetSslTargetNameOverride(server_name);
  auto channel = grpc::CreateCustomChannel(address, credentials, args);
  if (!channel->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(10))) {
    std::fprintf(stderr, "frametree-load: cannot connect to %s\n", address.c_str());
    std::exit(1);
  }
  return channel;
}

template <class Response>
struct CallState {
  grpc::ClientContext context;
  Response response;
};

// A unary callback call of `method` with a shared request (alive for the whole run).
template <class Stub, class Request, class Response>
Issue UnaryIssue(Stub* stub,
                 void (Stub::async_interface::*method)(grpc::ClientContext*, const Request*,
                                                       Response*,
                                                       std::function<void(grpc::Status)>),
                 const Request* request) {
  return [stub, method, request](std::function<void(const grpc::Status&)> done) {
    auto* call = new CallState<Response>();
    (stub->async()->*method)(&call->context, request, &call->response,
                             [call, done = std::move(done)](grpc::Status status) {
                               done(status);
                               delete call;
                             });
  };
}

void SetIdentity(ft::TransformInput* pose, double x, double y, double z) {
  auto* rt = pose->mutable_rotation_translation();
  rt->mutable_rotation()->set_w(1);
  rt->mutable_translation()->set_x(x);
  rt->mutable_translation()->set_y(y);
  rt->mutable_translation()->set_z(z);
}

// Upsert of a dynamic frame with one sample at the commit time.
void AddSampleUpsert(ft::PutFramesRequest* request, const std::string& name,
                     const std::string& parent, double x) {
  ft::UpsertFrame* up = request->add_operations()->mutable_upsert();
  up->set_name(name);
  up->set_parent(parent);
  up->set_kind(ft::FRAME_KIND_DYNAMIC);
  ft::Sample* s = up->add_samples();
  // A small rotation about z, so that composition does real work.
  auto* rt = s->mutable_pose()->mutable_rotation_translation();
  const double half = 0.05 + 1e-6 * x;
  rt->mutable_rotation()->set_w(std::cos(half));
  rt->mutable_rotation()->set_z(std::sin(half));
  rt->mutable_translation()->set_x(x);
  rt->mutable_translation()->set_y(0.1);
  rt->mutable_translation()->set_z(0.2);
}

std::string Link(int i) { return absl::StrCat("link_", i); }

void PutOrDie(ft::FrameTree::Stub* stub, const ft::PutFramesRequest& request) {
  grpc::ClientContext context;
  ft::PutFramesResponse response;
  grpc::Status s = stub->PutFrames(&context, request, &response);
  if (!s.ok()) {
    std::fprintf(stderr, "frametree-load: setup PutFrames failed: %d %s\n", s.error_code(),
                 s.error_message().c_str());
    std::exit(1);
  }
}

// The read tree: a static root "world" and a chain of dynamic frames link_1..link_8.
void SetUpTree(ft::FrameTree::Stub* stub) {
  ft::PutFramesRequest request;
  ft::UpsertFrame* world = request.add_operations()->mutable_upsert();
  world->set_name("world");
  world->set_kind(ft::FRAME_KIND_STATIC);
  SetIdentity(world->mutable_pose(), 0, 0, 0);
  for (int i = 1; i <= kChainDepth; ++i) {
    AddSampleUpsert(&request, Link(i), i == 1 ? "world" : Link(i - 1), 0.5 * i);
  }
  PutOrDie(stub, request);
}

ft::LookupRequest ChainLookup(int source, int target) {
  ft::LookupRequest r;
  r.set_target_frame(target == 0 ? "world" : Link(target));
  r.set_source_frame(Link(source));
  r.set_mode(ft::TIME_MODE_LATEST);
  return r;
}

// ---------------------------------------------------------------------------------------------
// Child processes

struct Child {
  pid_t pid = -1;
  FILE* out = nullptr;  // its stdout
  int in = -1;          // its stdin (closing it ends the echo server)
};

Child Spawn(const std::vector<std::string>& args) {
  int out_pipe[2], in_pipe[2];
  if (pipe(out_pipe) != 0 || pipe(in_pipe) != 0) {
    std::perror("pipe");
    std::exit(1);
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, out_pipe[1], 1);
  posix_spawn_file_actions_adddup2(&actions, in_pipe[0], 0);
  posix_spawn_file_actions_addclose(&actions, out_pipe[0]);
  posix_spawn_file_actions_addclose(&actions, in_pipe[1]);
  std::vector<std::string> full = {"/proc/self/exe"};
  full.insert(full.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : full) argv.push_back(a.data());
  argv.push_back(nullptr);
  Child child;
  if (posix_spawn(&child.pid, "/proc/self/exe", &actions, nullptr, argv.data(), environ) != 0) {
    std::perror("posix_spawn");
    std::exit(1);
  }
  posix_spawn_file_actions_destroy(&actions);
  close(out_pipe[1]);
  close(in_pipe[0]);
  fcntl(in_pipe[1], F_SETFD, FD_CLOEXEC);
  fcntl(out_pipe[0], F_SETFD, FD_CLOEXEC);
  child.out = fdopen(out_pipe[0], "r");
  child.in = in_pipe[1];
  return child;
}

std::string ReadLine(FILE* f) {
  std::string line;
  for (int c = std::fgetc(f); c != EOF && c != '\n'; c = std::fgetc(f)) {
    line.push_back(static_cast<char>(c));
  }
  return line;
}

void Reap(Child& child) {
  if (child.in >= 0) close(child.in);
  if (child.out != nullptr) std::fclose(child.out);
  int status = 0;
  waitpid(child.pid, &status, 0);
}

// ---------------------------------------------------------------------------------------------
// The echo server (role echo_server): the server's gRPC settings, nothing else.

class Subscriber;

class Hub {
 public:
  explicit Hub(int fanout_threads) : pool_(std::max(1, fanout_threads)) {}
  void Add(Subscriber* s) {
    std::lock_guard<std::mutex> lock(mu_);
    subscribers_.insert(s);
    parts_dirty_ = true;
  }
  // Waits until no Publish walk that may still reach `s` is running, so that OnDone may
  // delete it. Never called from a walk's own thread: gRPC runs the OnDone of a reactor of
  // ours (not inlineable) on its executor (ServerCallbackCall::ScheduleOnDone), never inside
  // a StartWrite.
  void Remove(Subscriber* s) {
    std::unique_lock<std::mutex> lock(mu_);
    subscribers_.erase(s);
    parts_dirty_ = true;
    walk_done_.wait(lock, [this] { return !walking_; });
  }
  void Publish(int64_t sequence);

 private:
  // As frametree-server's watch hub: whole connections per thread, about equal parts.
  void Partition();
  // By connection, as frametree-server orders its watch streams (server/service.cc).
  struct ByConnection {
    bool operator()(const Subscriber* a, const Subscriber* b) const;
  };
  std::mutex publish_mu_;  // one Publish walk at a time (held without mu_)
  std::mutex mu_;
  std::condition_variable walk_done_;
  bool walking_ = false;  // a Publish walks ordered_ without mu_
  std::set<Subscriber*, ByConnection> subscribers_;
  // Written under mu_ by Publish (holding publish_mu_), read by its walk without mu_.
  std::vector<Subscriber*> ordered_;
  std::vector<std::pair<size_t, size_t>> parts_;
  bool parts_dirty_ = true;
  frametree::server::FanOutPool pool_;  // the watch hub's own fan-out threads
};

// Subscribe is registered raw, as frametree-server registers WatchTransform: a Publish
// serializes its Tick once and every stream writes the same bytes.
class Subscriber final : public grpc::ServerWriteReactor<grpc::ByteBuffer> {
 public:
  Subscriber(Hub* hub, std::string connection) : connection(std::move(connection)), hub_(hub) {
    hub_->Add(this);
    StartSendInitialMetadata();
  }
  // `tick` is shared by every stream and written without a copy, as frametree-server writes
  // its shared serialized events (a grpc::ByteBuffer copy is a call into gRPC core).
  void Push(const std::shared_ptr<const grpc::ByteBuffer>& tick) {
    const grpc::ByteBuffer* next = nullptr;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (finished_) return;
      queue_.push_back(tick);
      if (writing_) return;
      writing_ = true;
      current_ = std::move(queue_.front());
      queue_.pop_front();
      next = current_.get();
    }
    StartWrite(next);
  }
  void OnWriteDone(bool ok) override {
    const grpc::ByteBuffer* next = nullptr;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (finished_) {  // cancelled while this write was in flight: OnCancel left Finish here
        writing_ = false;
        current_.reset();
        Finish(grpc::Status::CANCELLED);
        return;
      }
      if (!ok || queue_.empty()) {
        writing_ = false;
        current_.reset();
        return;
      }
      current_ = std::move(queue_.front());
      queue_.pop_front();
      next = current_.get();
    }
    StartWrite(next);
  }
  void OnCancel() override {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_) return;
    finished_ = true;
    // A write may be starting (StartWrite is called after the lock is released): Finish only
    // once it is done, never before a StartWrite.
    if (!writing_) Finish(grpc::Status::CANCELLED);
  }
  void OnDone() override {
    hub_->Remove(this);
    delete this;
  }
  const std::string connection;  // the client's address (one per connection)

 private:
  Hub* hub_;
  std::mutex mu_;
  std::deque<std::shared_ptr<const grpc::ByteBuffer>> queue_;
  bool writing_ = false;
  bool finished_ = false;  // cancelled (Finish is left to OnWriteDone while writing_)
  std::shared_ptr<const grpc::ByteBuffer> current_;  // being written
};

bool Hub::ByConnection::operator()(const Subscriber* a, const Subscriber* b) const {
  if (a->connection != b->connection) return a->connection < b->connection;
  return a < b;
}

void Hub::Partition() {
  ordered_.assign(subscribers_.begin(), subscribers_.end());
  parts_.clear();
  const size_t n = ordered_.size();
  const size_t threads = static_cast<size_t>(pool_.threads());
  size_t begin = 0;
  for (size_t t = 1; t < threads && begin < n; ++t) {
    const size_t ideal = begin + (n - begin) / (threads - t + 1);
    auto distance = [ideal](size_t i) { return i > ideal ? i - ideal : ideal - i; };
    size_t end = n;
    for (size_t i = begin + 1; i < n; ++i) {
      if (ordered_[i - 1]->connection == ordered_[i]->connection) continue;
      if (end == n || distance(i) < distance(end)) end = i;
      if (i >= ideal) break;
    }
    if (end == n) break;
    parts_.emplace_back(begin, end);
    begin = end;
  }
  if (begin < n || parts_.empty()) parts_.emplace_back(begin, n);
  parts_dirty_ = false;
}

void Hub::Publish(int64_t sequence) {
  fb::Tick tick;
  tick.set_sequence(sequence);
  grpc::Slice slice(tick.SerializeAsString());
  const auto bytes = std::make_shared<const grpc::ByteBuffer>(&slice, 1);
  // As frametree-server's watch hub, the walk runs without the registry's lock: a StartWrite
  // made here can run the handler of a new Subscribe call inline, which calls Add.
  std::lock_guard<std::mutex> walk(publish_mu_);
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (parts_dirty_) Partition();
    walking_ = true;
  }
  pool_.Run(static_cast<int>(parts_.size()), [this, &bytes](int part) {
    for (size_t i = parts_[part].first; i < parts_[part].second; ++i) ordered_[i]->Push(bytes);
  });
  {
    std::lock_guard<std::mutex> lock(mu_);
    walking_ = false;
  }
  walk_done_.notify_all();
}

// The durable-write baseline's log (Echo.Append with sync): the least a durable write service
// does, in the shape of frametree-server's write path for small writes (server/write_path.cc,
// leader/follower group commit; frametree hands a group of more than 64 frame operations to a
// thread of its own, the echo leads at every size) and with none of its work. A call that finds no
// group being written leads: its gRPC thread writes the payloads queued meanwhile with one pwrite,
// makes them durable with one fdatasync and answers them, and goes on until the queue is empty;
// calls arriving meanwhile only queue and form the next group. The file is a ring of kRingBytes,
// zero-filled and synced when made, so that a write changes no file metadata (as SQLite's WAL,
// rewritten from its start after a checkpoint).
class GroupLog {
 public:
  static constexpr off_t kRingBytes = 16 << 20;

  // The log in a new file in `dir` (removed at once: only its descriptor is kept); nullptr,
  // with the reason on stderr, if it cannot be made.
  static std::unique_ptr<GroupLog> Open(const std::string& dir) {
    std::string path = dir + "/frametree-load-echo-log.XXXXXX";
    const int fd = mkstemp(path.data());
    if (fd < 0) {
      std::fprintf(stderr, "echo server: cannot make a log file in %s: %s\n", dir.c_str(),
                   std::strerror(errno));
      return nullptr;
    }
    unlink(path.c_str());
    const std::string zeros(1 << 20, '\0');
    for (off_t at = 0; at < kRingBytes; at += static_cast<off_t>(zeros.size())) {
      if (pwrite(fd, zeros.data(), zeros.size(), at) != static_cast<ssize_t>(zeros.size())) {
        std::fprintf(stderr, "echo server: cannot fill the log file: %s\n", std::strerror(errno));
        close(fd);
        return nullptr;
      }
    }
    if (fsync(fd) != 0) {
      std::fprintf(stderr, "echo server: cannot sync the log file: %s\n", std::strerror(errno));
      close(fd);
      return nullptr;
    }
    return std::unique_ptr<GroupLog>(new GroupLog(fd));
  }
  // Runs after the server has shut down: no call leads any more.
  ~GroupLog() {
    close(fd_);
    if (groups_ > 0) {
      std::fprintf(stderr,
                   "echo server: %lld Append(sync) calls in %lld fdatasyncs (%.1f a group)\n",
                   static_cast<long long>(calls_), static_cast<long long>(groups_),
                   static_cast<double>(calls_) / static_cast<double>(groups_));
    }
  }
  void Submit(const std::string& payload, grpc::ServerUnaryReactor* reactor) {
    std::unique_lock<std::mutex> lock(mu_);
    queue_.push_back({payload, reactor});
    if (leading_) return;  // the leader takes it into its next group
    leading_ = true;
    std::string buffer;
    while (!queue_.empty()) {
      std::vector<Call> group;
      group.swap(queue_);
      lock.unlock();
      buffer.clear();
      for (const Call& c : group) buffer += c.payload;
      const grpc::Status status = Write(buffer);
      ++groups_;
      calls_ += static_cast<int64_t>(group.size());
      for (Call& c : group) c.reactor->Finish(status);
      lock.lock();
    }
    leading_ = false;
  }

 private:
  explicit GroupLog(int fd) : fd_(fd) {}
  struct Call {
    std::string payload;
    grpc::ServerUnaryReactor* reactor;
  };
  // Writes `bytes` at the ring's next offset (wrapping at its end), then fdatasyncs.
  grpc::Status Write(const std::string& bytes) {
    for (size_t done = 0; done < bytes.size();) {
      if (offset_ >= kRingBytes) offset_ = 0;
      const size_t n = std::min(bytes.size() - done, static_cast<size_t>(kRingBytes - offset_));
      const ssize_t w = pwrite(fd_, bytes.data() + done, n, offset_);
      if (w <= 0) return grpc::Status(grpc::StatusCode::UNAVAILABLE, std::strerror(errno));
      done += static_cast<size_t>(w);
      offset_ += w;
    }
    if (fdatasync(fd_) != 0) {
      return grpc::Status(grpc::StatusCode::UNAVAILABLE, std::strerror(errno));
    }
    return grpc::Status::OK;
  }

  const int fd_;
  std::mutex mu_;
  std::vector<Call> queue_;  // guarded by mu_
  bool leading_ = false;     // guarded by mu_
  // The leader's alone (one at a time, handed over under mu_).
  off_t offset_ = 0;
  int64_t groups_ = 0, calls_ = 0;
};

class EchoService final
    : public fb::Echo::WithRawCallbackMethod_Subscribe<fb::Echo::CallbackService> {
 public:
  EchoService(int fanout_threads, std::unique_ptr<GroupLog> log)
      : hub_(fanout_threads), log_(std::move(log)) {}
  grpc::ServerUnaryReactor* Empty(grpc::CallbackServerContext* context, const fb::Empty*,
                                  fb::Empty*) override {
    grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
    reactor->Finish(grpc::Status::OK);
    return reactor;
  }
  grpc::ServerUnaryReactor* EchoDoubles(grpc::CallbackServerContext* context,
                                        const fb::Doubles* request,
                                        fb::Doubles* response) override {
    *response->mutable_values() = request->values();
    grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
    reactor->Finish(grpc::Status::OK);
    return reactor;
  }
  grpc::ServerWriteReactor<grpc::ByteBuffer>* Subscribe(grpc::CallbackServerContext* context,
                                                        const grpc::ByteBuffer*) override {
    return new Subscriber(&hub_, context->peer());
  }
  grpc::ServerUnaryReactor* Publish(grpc::CallbackServerContext* context, const fb::Tick* request,
                                    fb::Empty*) override {
    hub_.Publish(request->sequence());
    grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
    reactor->Finish(grpc::Status::OK);
    return reactor;
  }
  grpc::ServerUnaryReactor* Append(grpc::CallbackServerContext* context,
                                   const fb::AppendRequest* request, fb::Empty*) override {
    grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
    if (!request->sync()) {
      reactor->Finish(grpc::Status::OK);
    } else if (log_ == nullptr) {
      reactor->Finish(grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                                   "the echo server has no log (--echo_log_dir)"));
    } else {
      log_->Submit(request->payload(), reactor);
    }
    return reactor;
  }

 private:
  Hub hub_;
  std::unique_ptr<GroupLog> log_;
};

int RunEchoServer() {
  std::unique_ptr<GroupLog> log;
  if (const std::string dir = absl::GetFlag(FLAGS_echo_log_dir); !dir.empty()) {
    log = GroupLog::Open(dir);
    if (log == nullptr) return 1;
  }
  EchoService service(absl::GetFlag(FLAGS_watch_fanout_threads), std::move(log));
  grpc::ServerBuilder builder;
  builder.RegisterService(&service);
  // The same settings as frametree-server (server/server.cc, defaults of server_main.cc).
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, 30000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 10000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 10000);
  builder.SetMaxReceiveMessageSize(64 << 20);
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr) return 1;
  std::printf("PORT %d\n", port);
  std::fflush(stdout);
  char buf[64];
  while (read(0, buf, sizeof buf) > 0) {
  }
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(200));
  return 0;
}

// ---------------------------------------------------------------------------------------------
// Streams (WatchTransform and the echo fan-out)

template <class Event>
class StreamReader final : public grpc::ClientReadReactor<Event> {
 public:
  using KeyFn = int64_t (*)(const Event&);
  explicit StreamReader(KeyFn key) : key_(key) { received_.reserve(4096); }
  void Begin() {
    this->StartRead(&event_);
    this->StartCall();
  }
  void OnReadInitialMetadataDone(bool) override { ready_.store(true); }
  void OnReadDone(bool ok) override {
    if (!ok) return;
    received_.push_back({key_(event_), NowNs()});
    ready_.store(true);
    this->StartRead(&event_);
  }
  void OnDone(const grpc::Status& status) override {
    std::lock_guard<std::mutex> lock(mu_);
    status_ = status;
    done_ = true;
    cv_.notify_all();
  }
  void Await() {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [this] { return done_; });
  }
  grpc::ClientContext context;
  bool ready() const { return ready_.load(); }
  // (key, receive time), in order; read only after Await().
  const std::vector<std::pair<int64_t, int64_t>>& received() const { return received_; }

 private:
  KeyFn key_;
  Event event_;
  std::atomic<bool> ready_{false};
  std::vector<std::pair<int64_t, int64_t>> received_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool done_ = false;
  grpc::Status status_;
};

// Fans `streams` readers over the connections `open` picks, runs `publish(i)` (which returns the
// key of the event it causes and records its send time) at `rate` for the window, then measures
// publish-send → event-receive for every (stream, event).
template <class Event>
json RunFanOut(int streams, double rate, const std::function<void(StreamReader<Event>*, int)>& open,
               typename StreamReader<Event>::KeyFn key,
               const std::function<bool(int64_t i, int64_t* key, int64_t* commit_wall)>& publish) {
  std::vector<std::unique_ptr<StreamReader<Event>>> readers;
  for (int i = 0; i < streams; ++i) {
    readers.push_back(std::make_unique<StreamReader<Event>>(key));
    open(readers.back().get(), i);
  }
  const int64_t ready_deadline = NowNs() + 10'000'000'000;
  for (auto& r : readers) {
    while (!r->ready() && NowNs() < ready_deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  const int64_t wall_minus_steady = WallNs() - NowNs();
  const Window w = NextWindow();
  std::map<int64_t, std::pair<int64_t, int64_t>> sent;  // key -> (send steady, commit wall)
  int64_t publish_errors = 0;
  const double period_ns = 1e9 / rate;
  const int64_t t0 = NowNs();
  for (int64_t i = 0;; ++i) {
    const int64_t due = t0 + static_cast<int64_t>(static_cast<double>(i) * period_ns);
    if (due >= w.end) break;
    SleepUntilNs(due);
    const int64_t send = NowNs();
    int64_t k = 0, commit_wall = 0;
    if (!publish(i, &k, &commit_wall)) {
      ++publish_errors;
      continue;
    }
    if (send >= w.begin) sent[k] = {send, commit_wall};
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  for (auto& r : readers) r->context.TryCancel();
  for (auto& r : readers) r->Await();
  std::vector<int64_t> send_to_receive, commit_to_receive;
  // A stream may coalesce (WatchTransform sends the newest revision when it falls behind):
  // the streams that ended up with the last commit of the window are counted apart.
  const int64_t last_key = sent.empty() ? 0 : sent.rbegin()->first;
  int64_t streams_up_to_date = 0;
  for (auto& r : readers) {
    int64_t newest = -1;
    for (const auto& [k, received_ns] : r->received()) newest = std::max(newest, k);
    if (!sent.empty() && newest >= last_key) ++streams_up_to_date;
    for (const auto& [k, received_ns] : r->received()) {
      auto it = sent.find(k);
      if (it == sent.end()) continue;
      send_to_receive.push_back(received_ns - it->second.first);
      if (it->second.second != 0) {
        commit_to_receive.push_back(received_ns + wall_minus_steady - it->second.second);
      }
    }
  }
  json j;
  j["streams"] = streams;
  j["commits"] = sent.size();
  j["commits_per_s"] = rate;
  j["publish_errors"] = publish_errors;
  const double expected = static_cast<double>(sent.size()) * streams;
  j["delivered_fraction"] =
      expected > 0 ? static_cast<double>(send_to_receive.size()) / expected : 0.0;
  j["streams_with_last_commit"] = streams_up_to_date;
  j["events_per_s"] =
      static_cast<double>(send_to_receive.size()) / (static_cast<double>(w.end - w.begin) * 1e-9);
  j["p50_us"] = Percentile(send_to_receive, 0.5) * 1e-3;
  j["p90_us"] = Percentile(send_to_receive, 0.9) * 1e-3;
  j["p99_us"] = Percentile(send_to_receive, 0.99) * 1e-3;
  if (!commit_to_receive.empty()) {
    j["commit_to_delivery_p50_us"] = Percentile(commit_to_receive, 0.5) * 1e-3;
    j["commit_to_delivery_p99_us"] = Percentile(commit_to_receive, 0.99) * 1e-3;
  }
  return j;
}

int64_t WatchKey(const ft::WatchTransformEvent& e) {
  return e.has_value() ? e.value().revision() : -1;
}
int64_t TickKey(const fb::Tick& t) { return t.sequence(); }

// ---------------------------------------------------------------------------------------------
// Workloads

struct Env {
  std::string target, durable_target, echo, tls_target;
  std::unique_ptr<ft::FrameTree::Stub> tls_service;
  std::shared_ptr<grpc::Channel> service_channel, echo_channel;
  std::unique_ptr<ft::FrameTree::Stub> service;
  std::unique_ptr<fb::Echo::Stub> echo_stub;
  std::unique_ptr<ft::FrameTree::Stub> baseline_service;  // lookup_pair
};

json Ratio(const json& service, const json& baseline, const char* field) {
  const double b = baseline.value(field, 0.0);
  return b > 0 ? json(service.value(field, 0.0) / b) : json(nullptr);
}

// The run with the median `field` of `runs` (the upper median of an even count).
json MedianRun(const std::vector<json>& runs, const char* field) {
  std::vector<json> sorted = runs;
  std::sort(sorted.begin(), sorted.end(), [field](const json& a, const json& b) {
    return a.value(field, 0.0) < b.value(field, 0.0);
  });
  return sorted[sorted.size() / 2];
}
// Every run's `field`, in run order.
json EachRun(const std::vector<json>& runs, const char* field) {
  json each = json::array();
  for (const json& r : runs) each.push_back(r.value(field, 0.0));
  return each;
}
// The (upper) median of `v`; 0 if empty.
double MedianOf(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

// Runs each of `sides` --repeats times (at least once), once each a repeat; a null side is not
// run. With `alternate`, repeat r starts at the (r mod n)th of the n sides that run and goes
// round, so that no side always goes first. Returns each side's runs, in run order.
std::vector<std::vector<json>> InTurn(const std::vector<std::function<json()>>& sides,
                                      bool alternate) {
  std::vector<std::vector<json>> runs(sides.size());
  std::vector<size_t> live;
  for (size_t i = 0; i < sides.size(); ++i) {
    if (sides[i]) live.push_back(i);
  }
  for (int r = 0; r < std::max(1, absl::GetFlag(FLAGS_repeats)); ++r) {
    for (size_t k = 0; k < live.size(); ++k) {
      const size_t i = live[alternate ? (static_cast<size_t>(r) + k) % live.size() : k];
      runs[i].push_back(sides[i]());
    }
  }
  return runs;
}

// InTurn of two sides: with `alternate`, odd repeats run `b` first.
std::pair<std::vector<json>, std::vector<json>> Alternately(const std::function<json()>& a,
                                                            const std::function<json()>& b,
                                                            bool alternate) {
  std::vector<std::vector<json>> runs = InTurn({a, b}, alternate);
  return {std::move(runs[0]), std::move(runs[1])};
}

// Runs the service and its echo baseline alternately --repeats times, so that a noisy
// neighbour hits both alike. The ratio is the median of the repeats' own ratios (each compares
// two runs a second apart); "service" and "echo" are each side's run with the median `field`.
// With `alternate`, odd repeats run the baseline first, so that neither side always goes first.
// Each repeat's ratio a[i] / b[i] of `field`, for the repeats both sides ran (a zero baseline's
// repeat is left out).
std::vector<double> RepeatRatios(const std::vector<json>& a, const std::vector<json>& b,
                                 const char* field) {
  std::vector<double> ratios;
  for (size_t i = 0; i < a.size() && i < b.size(); ++i) {
    const json ratio = Ratio(a[i], b[i], field);
    if (ratio.is_number()) ratios.push_back(ratio.get<double>());
  }
  return ratios;
}

json Paired(const std::function<json()>& service, const std::function<json()>& echo,
            const char* field, const std::string& baseline, bool alternate = false) {
  const auto [s, e] = Alternately(service, echo, alternate);
  const std::vector<double> ratios = RepeatRatios(s, e, field);
  const json each = ratios;
  const json ratio = ratios.empty() ? json(nullptr) : json(MedianOf(ratios));
  return {{"service", MedianRun(s, field)},
          {"echo", MedianRun(e, field)},
          {"baseline", baseline},
          {"ratio_field", field},
          {"ratio", ratio},
          {"ratio_each_repeat", each},
          {"repeats", s.size()}};
}

// One Paired row of calls/s per in-flight count: `ours(n)` beside `baseline(n)`.
json InFlightRows(const char* label, std::initializer_list<int> in_flights,
                  const std::function<json(int)>& ours, const std::function<json(int)>& baseline,
                  const std::string& baseline_name, bool alternate = false) {
  json rows = json::array();
  for (int in_flight : in_flights) {
    json row = Paired([&] { return ours(in_flight); }, [&] { return baseline(in_flight); },
                      "calls_per_s", baseline_name, alternate);
    row["in_flight"] = in_flight;
    std::fprintf(stderr, "%s in_flight=%d: %.0f/s vs baseline %.0f/s\n", label, in_flight,
                 row["service"]["calls_per_s"].get<double>(),
                 row["echo"]["calls_per_s"].get<double>());
    rows.push_back(row);
  }
  return rows;
}

// Unary Lookups of `request` on `stub`, n in flight.
std::function<json(int)> LookupsOn(ft::FrameTree::Stub* stub, const ft::LookupRequest* request) {
  return [stub, request](int in_flight) {
    return RunClosed(in_flight,
                     UnaryIssue(stub, &ft::FrameTree::Stub::async_interface::Lookup, request));
  };
}

json LookupWorkload(Env& env) {
  const ft::LookupRequest request = ChainLookup(kChainDepth, 0);
  const fb::Empty empty;
  return InFlightRows(
      "lookup", {1, 4, 16, 64}, LookupsOn(env.service.get(), &request),
      [&](int in_flight) {
        return RunClosed(in_flight, UnaryIssue(env.echo_stub.get(),
                                               &fb::Echo::Stub::async_interface::Empty, &empty));
      },
      "Echo.Empty (empty message), same in flight, one connection");
}

// The lookup workload's unary Lookup on --target beside the same Lookup on --baseline_target,
// alternating run by run (each side first in half of the repeats): two servers compared under
// the same client and the same background load, a second apart.
json LookupPairWorkload(Env& env) {
  const ft::LookupRequest request = ChainLookup(kChainDepth, 0);
  return InFlightRows("lookup pair", {1, 4, 16, 64}, LookupsOn(env.service.get(), &request),
                      LookupsOn(env.baseline_service.get(), &request),
                      "Lookup on --baseline_target, same request, same in flight, alternating",
                      /*alternate=*/true);
}

// LookupBatch of N lookups (items = lookups) beside an echo of N x 8 packed doubles both ways
// (one dual quaternion's worth of payload per lookup).
json BatchWorkload(Env& env) {
  const int n = absl::GetFlag(FLAGS_batch_lookups);
  ft::LookupBatchRequest request;
  for (int i = 0; i < n; ++i) {
    const int source = 1 + i % kChainDepth;
    const int target = (i / kChainDepth) % 2 == 0 ? 0 : 1 + (i * 7 + 3) % kChainDepth;
    *request.add_lookups() = ChainLookup(source, target == source ? 0 : target);
  }
  fb::Doubles doubles;
  for (int i = 0; i < n * 8; ++i) doubles.add_values(0.001 * i);
  json rows = json::array();
  for (int in_flight : {1, 2}) {
    json row = Paired(
        [&] {
          return RunClosed(in_flight,
                           UnaryIssue(env.service.get(),
                                      &ft::FrameTree::Stub::async_interface::LookupBatch, &request),
                           n);
        },
        [&] {
          return RunClosed(in_flight,
                           UnaryIssue(env.echo_stub.get(),
                                      &fb::Echo::Stub::async_interface::EchoDoubles, &doubles),
                           n);
        },
        "items_per_s", absl::StrCat("Echo.EchoDoubles of ", n, " x 8 packed doubles both ways"));
    row["lookups_per_call"] = n;
    row["in_flight"] = in_flight;
    std::fprintf(stderr, "batch in_flight=%d: %.0f lookups/s vs echo %.0f items/s\n", in_flight,
                 row["service"]["items_per_s"].get<double>(),
                 row["echo"]["items_per_s"].get<double>());
    rows.push_back(row);
  }
  return rows;
}

json ApplyWorkload(Env& env) {
  const int n = absl::GetFlag(FLAGS_apply_points);
  ft::ApplyRequest request;
  *request.mutable_transform()->mutable_lookup() = ChainLookup(kChainDepth, 0);
  fb::Doubles doubles;
  for (int i = 0; i < 3 * n; ++i) {
    const double v = std::sin(0.37 * i) * 10.0;
    request.add_points(v);
    doubles.add_values(v);
  }
  json rows = json::array();
  for (int in_flight : {1, 2}) {
    json row = Paired(
        [&] {
          return RunClosed(
              in_flight,
              UnaryIssue(env.service.get(), &ft::FrameTree::Stub::async_interface::Apply, &request),
              n);
        },
        [&] {
          return RunClosed(in_flight,
                           UnaryIssue(env.echo_stub.get(),
                                      &fb::Echo::Stub::async_interface::EchoDoubles, &doubles),
                           n);
        },
        "items_per_s", absl::StrCat("Echo.EchoDoubles of the same ", 3 * n, " packed doubles"));
    row["points_per_call"] = n;
    row["in_flight"] = in_flight;
    std::fprintf(stderr, "apply in_flight=%d: %.0f points/s vs echo %.0f/s\n", in_flight,
                 row["service"]["items_per_s"].get<double>(),
                 row["echo"]["items_per_s"].get<double>());
    rows.push_back(row);
  }
  return rows;
}

json PutWorkload(Env& env) {
  const double rate = absl::GetFlag(FLAGS_put_rate);
  const int batch = absl::GetFlag(FLAGS_put_batch);
  ft::PutFramesRequest request;
  for (int i = 0; i < batch; ++i) AddSampleUpsert(&request, absl::StrCat("put_", i), "world", i);
  PutOrDie(env.service.get(), request);
  const fb::Empty empty;
  json row = Paired(
      [&] {
        return RunOpenLoop(rate,
                           UnaryIssue(env.service.get(),
                                      &ft::FrameTree::Stub::async_interface::PutFrames, &request),
                           512, batch);
      },
      [&] {
        return RunOpenLoop(
            rate, UnaryIssue(env.echo_stub.get(), &fb::Echo::Stub::async_interface::Empty, &empty));
      },
      "p99_us", "Echo.Empty at the same target rate (ratio: p99 latency)");
  row["frame_updates_per_call"] = batch;
  row["target_calls_per_s"] = rate;
  row["achieved_over_target"] = row["service"]["calls_per_s"].get<double>() / rate;
  std::fprintf(stderr, "put at %.0f/s: achieved %.0f/s p99 %.0f us (echo p99 %.0f us)\n", rate,
               row["service"]["calls_per_s"].get<double>(), row["service"]["p99_us"].get<double>(),
               row["echo"]["p99_us"].get<double>());
  return row;
}

json WatchWorkload(Env& env) {
  const int streams = absl::GetFlag(FLAGS_watch_streams);
  const double rate = absl::GetFlag(FLAGS_watch_rate);
  std::vector<std::shared_ptr<grpc::Channel>> service_channels, echo_channels;
  std::vector<std::unique_ptr<ft::FrameTree::Stub>> service_stubs;
  std::vector<std::unique_ptr<fb::Echo::Stub>> echo_stubs;
  const int connections = std::max(1, absl::GetFlag(FLAGS_watch_connections));
  for (int c = 0; c < connections; ++c) {
    service_channels.push_back(Connect(env.target, 100 + c));
    service_stubs.push_back(ft::FrameTree::NewStub(service_channels.back()));
    echo_channels.push_back(Connect(env.echo, 100 + c));
    echo_stubs.push_back(fb::Echo::NewStub(echo_channels.back()));
  }
  ft::WatchTransformRequest watch;
  *watch.mutable_lookup() = ChainLookup(kChainDepth, 0);
  auto run_service = [&] {
    return RunFanOut<ft::WatchTransformEvent>(
        streams, rate,
        [&](StreamReader<ft::WatchTransformEvent>* r, int i) {
          service_stubs[i % connections]->async()->WatchTransform(&r->context, &watch, r);
          r->Begin();
        },
        &WatchKey,
        [&](int64_t i, int64_t* key, int64_t* commit_wall) {
          ft::PutFramesRequest put;
          AddSampleUpsert(&put, Link(kChainDepth / 2), Link(kChainDepth / 2 - 1),
                          0.5 * (kChainDepth / 2) + 1e-4 * static_cast<double>(i + 1));
          grpc::ClientContext context;
          ft::PutFramesResponse response;
          if (!env.service->PutFrames(&context, put, &response).ok()) return false;
          *key = response.revision();
          *commit_wall =
              response.commit_time().seconds() * 1'000'000'000 + response.commit_time().nanos();
          return true;
        });
  };
  const fb::Empty empty;
  auto run_echo = [&] {
    return RunFanOut<fb::Tick>(
        streams, rate,
        [&](StreamReader<fb::Tick>* r, int i) {
          echo_stubs[i % connections]->async()->Subscribe(&r->context, &empty, r);
          r->Begin();
        },
        &TickKey,
        [&](int64_t i, int64_t* key, int64_t*) {
          fb::Tick tick;
          tick.set_sequence(i + 1);
          grpc::ClientContext context;
          fb::Empty response;
          if (!env.echo_stub->Publish(&context, tick, &response).ok()) return false;
          *key = i + 1;
          return true;
        });
  };
  // --repeats runs of each side, alternately (the echo first in odd repeats); each side's run
  // with the median p99 is kept (the service's by commit-to-delivery p99, the figure judged).
  const auto [services, echoes] = Alternately(run_service, run_echo, /*alternate=*/true);
  for (size_t i = 0; i < services.size(); ++i) {
    std::fprintf(stderr, "watch x%d: p99 %.0f us (commit->delivery p99 %.0f us) vs echo %.0f us\n",
                 streams, services[i]["p99_us"].get<double>(),
                 services[i].value("commit_to_delivery_p99_us", 0.0),
                 echoes[i]["p99_us"].get<double>());
  }
  // Without commit times (no field in any run) the median is taken on send-to-receive p99.
  const json service = MedianRun(services, services[0].contains("commit_to_delivery_p99_us")
                                               ? "commit_to_delivery_p99_us"
                                               : "p99_us");
  const json echo = MedianRun(echoes, "p99_us");
  return {{"service", service},
          {"echo", echo},
          {"repeats", services.size()},
          {"service_commit_to_delivery_p99_each_repeat",
           EachRun(services, "commit_to_delivery_p99_us")},
          {"echo_p99_each_repeat", EachRun(echoes, "p99_us")},
          {"connections", connections},
          {"baseline", "Echo.Publish fanned out to as many Echo.Subscribe streams"},
          {"ratio_field", "p99_us"},
          {"ratio", Ratio(service, echo, "p99_us")}};
}

// One client process of the mixed run: lookups in flight plus paced writes of its own frame.
int RunMixedChild() {
  const std::string target = absl::GetFlag(FLAGS_target);
  const bool echo = absl::GetFlag(FLAGS_mixed_kind) == "echo";
  const int index = absl::GetFlag(FLAGS_mixed_index);
  auto channel = Connect(target, 200 + index);
  auto service = ft::FrameTree::NewStub(channel);
  auto echo_stub = fb::Echo::NewStub(channel);
  const ft::LookupRequest lookup = ChainLookup(kChainDepth, 0);
  ft::PutFramesRequest put;
  AddSampleUpsert(&put, absl::StrCat("mixed_", index), Link(kChainDepth), 1.0);
  const fb::Empty empty;
  if (!echo) PutOrDie(service.get(), put);
  Issue read =
      echo ? UnaryIssue(echo_stub.get(), &fb::Echo::Stub::async_interface::Empty, &empty)
           : UnaryIssue(service.get(), &ft::FrameTree::Stub::async_interface::Lookup, &lookup);
  Issue write =
      echo ? read
           : UnaryIssue(service.get(), &ft::FrameTree::Stub::async_interface::PutFrames, &put);
  json writes;
  std::thread writer([&] { writes = RunOpenLoop(absl::GetFlag(FLAGS_mixed_write_rate), write); });
  json reads = RunClosed(absl::GetFlag(FLAGS_mixed_in_flight), read);
  writer.join();
  std::printf("%s\n", json({{"reads", reads}, {"writes", writes}}).dump().c_str());
  return 0;
}

json MixedRun(const std::string& address, const std::string& kind) {
  const int processes = absl::GetFlag(FLAGS_mixed_processes);
  std::vector<Child> children;
  for (int i = 0; i < processes; ++i) {
    children.push_back(
        Spawn({"--role=mixed_child", "--target=" + address, "--mixed_kind=" + kind,
               absl::StrCat("--mixed_index=", i),
               absl::StrCat("--mixed_in_flight=", absl::GetFlag(FLAGS_mixed_in_flight)),
               absl::StrCat("--mixed_write_rate=", absl::GetFlag(FLAGS_mixed_write_rate)),
               "--duration=" + absl::FormatDuration(absl::GetFlag(FLAGS_duration)),
               "--warmup=" + absl::FormatDuration(absl::GetFlag(FLAGS_warmup))}));
  }
  double reads = 0, writes = 0, read_p99 = 0, write_p99 = 0, read_p50 = 0;
  int64_t errors = 0;
  json per_process = json::array();
  for (Child& c : children) {
    const std::string line = ReadLine(c.out);
    Reap(c);
    json j = json::parse(line, nullptr, false);
    if (j.is_discarded()) {
      std::fprintf(stderr, "frametree-load: mixed child printed '%s'\n", line.c_str());
      continue;
    }
    per_process.push_back(j);
    reads += j["reads"]["calls_per_s"].get<double>();
    writes += j["writes"]["calls_per_s"].get<double>();
    read_p50 = std::max(read_p50, j["reads"]["p50_us"].get<double>());
    read_p99 = std::max(read_p99, j["reads"]["p99_us"].get<double>());
    write_p99 = std::max(write_p99, j["writes"]["p99_us"].get<double>());
    errors += j["reads"]["errors"].get<int64_t>() + j["writes"]["errors"].get<int64_t>();
  }
  return {{"processes", processes},
          {"reads_per_s", reads},
          {"writes_per_s", writes},
          {"read_p50_us_max_over_processes", read_p50},
          {"read_p99_us_max_over_processes", read_p99},
          {"write_p99_us_max_over_processes", write_p99},
          {"errors", errors},
          {"per_process", per_process}};
}

json MixedWorkload(Env& env) {
  json service = MixedRun(env.target, "service");
  json echo = MixedRun(env.echo, "echo");
  std::fprintf(stderr, "mixed: %.0f reads/s + %.0f writes/s vs echo %.0f + %.0f\n",
               service["reads_per_s"].get<double>(), service["writes_per_s"].get<double>(),
               echo["reads_per_s"].get<double>(), echo["writes_per_s"].get<double>());
  return {{"in_flight_per_process", absl::GetFlag(FLAGS_mixed_in_flight)},
          {"write_rate_per_process", absl::GetFlag(FLAGS_mixed_write_rate)},
          {"service", service},
          {"echo", echo},
          {"baseline", "the same processes calling Echo.Empty for reads and writes"},
          {"ratio_field", "reads_per_s"},
          {"ratio", Ratio(service, echo, "reads_per_s")}};
}

// `writers` clients, each on its own connection with one call in flight, each PutFrames
// carrying `batch` updates of the writer's own frames.
// Writer w's PutFrames request of the durable workload: `batch` sample upserts of its own frames.
ft::PutFramesRequest WriterRequest(const std::string& tag, int w, int batch) {
  ft::PutFramesRequest request;
  for (int i = 0; i < batch; ++i) {
    AddSampleUpsert(&request, absl::StrCat(tag, "_w", w, "_f", i), "world", i);
  }
  return request;
}

// `writers` closed loops of one call each, loop w issuing `issue_for(w)`; `batch` frame updates
// a call.
json RunWriters(int writers, int batch, const std::function<Issue(int)>& issue_for) {
  const Window win = NextWindow();
  Recorder recorder(win.begin, win.end);
  std::vector<std::unique_ptr<ClosedLoop>> loops;
  for (int w = 0; w < writers; ++w) {
    loops.push_back(std::make_unique<ClosedLoop>(issue_for(w), &recorder));
  }
  for (auto& l : loops) l->Start(1);
  for (auto& l : loops) l->Wait();
  json j = recorder.Summary(batch);
  j["writers"] = writers;
  j["frame_updates_per_call"] = batch;
  return j;
}

json Writers(const std::string& address, int writers, int batch, const std::string& tag) {
  std::vector<std::shared_ptr<grpc::Channel>> channels;
  std::vector<std::unique_ptr<ft::FrameTree::Stub>> stubs;
  std::vector<ft::PutFramesRequest> requests;
  for (int w = 0; w < writers; ++w) {
    channels.push_back(Connect(address, 300 + w));
    stubs.push_back(ft::FrameTree::NewStub(channels.back()));
    requests.push_back(WriterRequest(tag, w, batch));
    PutOrDie(stubs.back().get(), requests[w]);
  }
  return RunWriters(writers, batch, [&](int w) {
    return UnaryIssue(stubs[w].get(), &ft::FrameTree::Stub::async_interface::PutFrames,
                      &requests[w]);
  });
}

// The same writers against the echo server's Append, each call carrying `payload_bytes`
// (a PutFrames request's size); with `sync`, answered after the group's fdatasync.
json EchoWriters(const std::string& address, int writers, int batch, size_t payload_bytes,
                 bool sync) {
  std::vector<std::shared_ptr<grpc::Channel>> channels;
  std::vector<std::unique_ptr<fb::Echo::Stub>> stubs;
  fb::AppendRequest request;
  request.set_payload(std::string(payload_bytes, 'x'));
  request.set_sync(sync);
  for (int w = 0; w < writers; ++w) {
    channels.push_back(Connect(address, 300 + w));
    stubs.push_back(fb::Echo::NewStub(channels.back()));
  }
  return RunWriters(writers, batch, [&](int w) {
    return UnaryIssue(stubs[w].get(), &fb::Echo::Stub::async_interface::Append, &request);
  });
}

json DurableWorkload(Env& env) {
  json rows = json::array();
  struct Case {
    int writers, batch;
    const char* tag;
  };
  std::vector<Case> cases;
  for (absl::string_view spec : absl::StrSplit(absl::GetFlag(FLAGS_durable_cases), ',')) {
    const std::vector<std::string> parts = absl::StrSplit(spec, 'x');
    Case c{0, 0, ""};
    if (parts.size() != 2 || !absl::SimpleAtoi(parts[0], &c.writers) ||
        !absl::SimpleAtoi(parts[1], &c.batch) || c.writers < 1 || c.batch < 1) {
      std::fprintf(stderr, "--durable_cases: '%s' is not WRITERSxUPDATES_PER_CALL\n",
                   std::string(spec).c_str());
      std::exit(2);
    }
    // The tags of the two default cases are kept, so their frames keep their names.
    c.tag = c.batch == 1 ? "dur_s" : "dur_b";
    cases.push_back(c);
  }
  for (const Case& c : cases) {
    json row = {{"writers", c.writers}, {"frame_updates_per_call", c.batch}};
    // --repeats runs of each store, in turn (each goes first in some repeats), with the echo
    // server's Append answered at once and after a group fdatasync (the transport's own
    // durable-write figure: the same writers and request size), when --durable_echo_dir is
    // given. Each side's run with the median updates/s is kept, the p99 judged is the median of
    // the durable runs' p99s, and the ratio the median of the repeats' own ratios.
    std::function<json()> run_durable, run_echo, run_echo_sync;
    if (!env.durable_target.empty()) {
      run_durable = [&] { return Writers(env.durable_target, c.writers, c.batch, c.tag); };
    }
    const size_t bytes = WriterRequest(c.tag, 0, c.batch).ByteSizeLong();
    if (!absl::GetFlag(FLAGS_durable_echo_dir).empty()) {
      run_echo = [&] { return EchoWriters(env.echo, c.writers, c.batch, bytes, false); };
      run_echo_sync = [&] { return EchoWriters(env.echo, c.writers, c.batch, bytes, true); };
    }
    const std::vector<std::vector<json>> runs =
        InTurn({[&] { return Writers(env.target, c.writers, c.batch, c.tag); }, run_durable,
                run_echo, run_echo_sync},
               /*alternate=*/true);
    const std::vector<json>& memory = runs[0];
    const std::vector<json>& durable = runs[1];
    if (!runs[3].empty()) {
      row["echo_payload_bytes"] = bytes;
      row["echo_append"] = MedianRun(runs[2], "items_per_s");
      row["echo_append_items_per_s_each_repeat"] = EachRun(runs[2], "items_per_s");
      row["echo_append_sync"] = MedianRun(runs[3], "items_per_s");
      row["echo_append_sync_items_per_s_each_repeat"] = EachRun(runs[3], "items_per_s");
      const std::vector<double> over_echo = RepeatRatios(durable, runs[3], "items_per_s");
      if (!over_echo.empty()) row["durable_over_echo_append_sync"] = MedianOf(over_echo);
      std::fprintf(stderr, "writers=%d batch=%d: echo Append %.0f updates/s, with fdatasync %.0f\n",
                   c.writers, c.batch, row["echo_append"]["items_per_s"].get<double>(),
                   row["echo_append_sync"]["items_per_s"].get<double>());
    }
    const std::vector<double> ratios = RepeatRatios(durable, memory, "items_per_s");
    std::vector<double> p99s;
    for (const json& run : durable) p99s.push_back(run.value("p99_us", 0.0));
    row["repeats"] = memory.size();
    row["memory"] = MedianRun(memory, "items_per_s");
    row["memory_items_per_s_each_repeat"] = EachRun(memory, "items_per_s");
    if (!durable.empty()) {
      row["durable"] = MedianRun(durable, "items_per_s");
      row["durable_items_per_s_each_repeat"] = EachRun(durable, "items_per_s");
      row["durable_p99_us_each_repeat"] = EachRun(durable, "p99_us");
      row["durable_p99_median_us"] = MedianOf(p99s);
      row["durable_over_memory"] = MedianOf(ratios);
    }
    std::fprintf(stderr, "writers=%d batch=%d: memory %.0f updates/s, durable %.0f (p99 %.0f us)\n",
                 c.writers, c.batch, row["memory"]["items_per_s"].get<double>(),
                 row.contains("durable") ? row["durable"]["items_per_s"].get<double>() : 0.0,
                 row.contains("durable") ? row["durable_p99_median_us"].get<double>() : 0.0);
    rows.push_back(row);
  }
  return rows;
}

// Unary Lookup over TLS beside the same Lookup in plaintext (both servers --store=memory, the
// same tree), alternately, at the same concurrency on one connection each.
json TlsWorkload(Env& env) {
  if (env.tls_service == nullptr) return json::array();
  const ft::LookupRequest request = ChainLookup(kChainDepth, 0);
  return InFlightRows("tls lookup", {1, 16, 64}, LookupsOn(env.tls_service.get(), &request),
                      LookupsOn(env.service.get(), &request),
                      "plaintext Lookup on --target (same build, --store=memory), same in flight");
}

// gRPC 1.51 (without a background poller) runs callback-API completions on a process-wide
// completion queue with its own "nexting" threads, created by the first channel that makes a
// callback call and torn down when the last such channel is destroyed. A workload that destroys
// all of its channels (Writers) and creates new ones then races that teardown: the process
// crashed in grpc_completion_queue_next in about 1 run in 3 of `--workloads=durable` (a nexting
// thread of the torn-down queue still running). One callback call on the channel that lives for
// the whole run keeps the queue up until exit.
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

int RunClient() {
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
      {"lookup", &LookupWorkload},         {"batch", &BatchWorkload},
      {"apply", &ApplyWorkload},           {"put", &PutWorkload},
      {"watch", &WatchWorkload},           {"mixed", &MixedWorkload},
      {"durable", &DurableWorkload},       {"tls", &TlsWorkload},
      {"lookup_pair", &LookupPairWorkload}};
  if (workloads.count("lookup_pair") != 0 && env.baseline_service == nullptr) {
    std::fprintf(stderr, "frametree-load: the lookup_pair workload needs --baseline_target\n");
    return 2;
  }
  for (const auto& [name, run] : all) {
    if (workloads.count(name) != 0) out[name] = run(env);
  }
  if (echo_child.pid > 0) Reap(echo_child);

  const std::string path = absl::GetFlag(FLAGS_out);
  if (path.empty()) {
    std::printf("%s\n", out.dump(2).c_str());
  } else {
    std::ofstream(path) << out.dump(2) << "\n";
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  // As in frametree-server (server_main.cc): gRPC's own absl::Mutex locks skip Debian's
  // deadlock detector, in the client and in the echo server alike.
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  const std::string role = absl::GetFlag(FLAGS_role);
  if (role == "echo_server") return RunEchoServer();
  if (role == "mixed_child") return RunMixedChild();
  return RunClient();
}
