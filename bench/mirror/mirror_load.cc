// The loader of the process-level mirror benchmarks (bench/mirror/mirror_processes.py): a tree
// of dynamic frames with a history each, and single-frame sample writes at a fixed rate with
// the server's CPU time around them. Prints one JSON line; exits 1 on a failed call.
//
// The tree: a static root "world", P = max(1, N/100) dynamic parents p<i> under it and the
// other N - P dynamic frames as children p<i>_c<j> (about 100 a parent), each with --samples
// samples 10 ms apart from --stamp_base_ns on (the server's default window of 10 s keeps them).
//
//   --mode=load  --frames=N --samples=S --batch_bytes=B
//       PutFrames of the whole tree, parents first, one call at a time, each request at most B
//       bytes (a frame's upsert is never split; frames per request follow from the sizes).
//   --mode=write --frames=N --rate=R --duration=D --warmup=W --first_sample=K --cpu_pids=...
//       single-sample PutFrames of one frame each, frame k mod N for the k-th, paced at R a
//       second (one call at a time); after W, /proc/PID/stat utime+stime of every --cpu_pids
//       process is read, again after D of writes (once the last answer is in).
#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/time/time.h"
#include "bench/load/clock.h"
#include "frametree/v1/frametree.grpc.pb.h"
#include "nlohmann/json.hpp"

ABSL_FLAG(std::string, target, "127.0.0.1:50051", "the server, HOST:PORT");
ABSL_FLAG(std::string, mode, "load", "load or write");
ABSL_FLAG(int64_t, frames, 10000, "dynamic frames in the tree");
ABSL_FLAG(int, samples, 100, "samples per frame (load)");
ABSL_FLAG(int64_t, batch_bytes, 1 << 20, "most bytes per PutFrames request (load)");
ABSL_FLAG(int64_t, stamp_base_ns, 0, "stamp of sample 0 (ns since the epoch; 0: now - 60 s)");
ABSL_FLAG(double, rate, 200, "writes a second (write)");
ABSL_FLAG(absl::Duration, duration, absl::Seconds(5), "the measured window (write)");
ABSL_FLAG(absl::Duration, warmup, absl::Milliseconds(500), "writes before the window (write)");
ABSL_FLAG(int64_t, first_sample, 100, "the sample index the first write of a frame uses");
ABSL_FLAG(std::string, cpu_pids, "", "processes whose CPU time the window measures (write)");
ABSL_FLAG(absl::Duration, timeout, absl::Seconds(300), "deadline of each call");

namespace frametree::mirror_bench {
namespace {

namespace ft = frametree::v1;
using json = nlohmann::json;
using load::NowNs;

constexpr int64_t kSampleSpacingNs = 10'000'000;  // 10 ms

[[noreturn]] void Die(const std::string& what) {
  std::cout << json{{"error", what}}.dump() << std::endl;
  std::exit(1);
}

class Tree {
 public:
  explicit Tree(int64_t frames) : frames_(frames), parents_(std::max<int64_t>(1, frames / 100)) {}
  int64_t frames() const { return frames_; }
  int64_t parents() const { return parents_; }
  // Frame i (parents first, then each parent's children together) and its parent.
  std::string Name(int64_t i) const {
    if (i < parents_) return absl::StrCat("p", i);
    const int64_t k = i - parents_;
    const int64_t per = (frames_ - parents_ + parents_ - 1) / parents_;  // children a parent
    return absl::StrCat("p", k / per, "_c", k % per);
  }
  std::string Parent(int64_t i) const {
    if (i < parents_) return "world";
    const int64_t per = (frames_ - parents_ + parents_ - 1) / parents_;
    return absl::StrCat("p", (i - parents_) / per);
  }

 private:
  int64_t frames_, parents_;
};

// Sample `index` of frame `frame`: a unit quaternion with every component set and a translation,
// both varying a little with the frame and the index, stamped stamp_base + index * 10 ms.
void AddSample(ft::UpsertFrame* up, int64_t frame, int64_t index, int64_t stamp_base_ns) {
  ft::Sample* s = up->add_samples();
  const int64_t stamp = stamp_base_ns + index * kSampleSpacingNs;
  s->mutable_stamp()->set_seconds(stamp / 1'000'000'000);
  s->mutable_stamp()->set_nanos(static_cast<int32_t>(stamp % 1'000'000'000));
  auto* rt = s->mutable_pose()->mutable_rotation_translation();
  const double half = 0.1 + 1e-3 * static_cast<double>(index) + 1e-6 * static_cast<double>(frame);
  const double c = std::cos(half), sn = std::sin(half) / std::sqrt(3.0);
  rt->mutable_rotation()->set_w(c);
  rt->mutable_rotation()->set_x(sn);
  rt->mutable_rotation()->set_y(sn);
  rt->mutable_rotation()->set_z(sn);
  rt->mutable_translation()->set_x(0.5 + 1e-3 * static_cast<double>(index));
  rt->mutable_translation()->set_y(0.25 + 1e-7 * static_cast<double>(frame));
  rt->mutable_translation()->set_z(0.125);
}

std::chrono::system_clock::time_point Deadline() {
  return std::chrono::system_clock::now() + absl::ToChronoNanoseconds(absl::GetFlag(FLAGS_timeout));
}

// One PutFrames; its revision, or exits naming `what`.
int64_t Put(ft::FrameTree::Stub* stub, const ft::PutFramesRequest& request,
            const std::string& what) {
  grpc::ClientContext context;
  context.set_deadline(Deadline());
  context.set_wait_for_ready(true);
  ft::PutFramesResponse response;
  const grpc::Status s = stub->PutFrames(&context, request, &response);
  if (!s.ok()) Die(absl::StrCat(what, ": ", s.error_message(), " (code ", s.error_code(), ")"));
  return response.revision();
}

int64_t StampBase() {
  const int64_t base = absl::GetFlag(FLAGS_stamp_base_ns);
  return base != 0 ? base : load::WallNs() - 60'000'000'000;
}

json Load(ft::FrameTree::Stub* stub, const Tree& tree) {
  const int samples = absl::GetFlag(FLAGS_samples);
  const int64_t limit = absl::GetFlag(FLAGS_batch_bytes);
  const int64_t base = StampBase();
  const int64_t t0 = NowNs();
  ft::PutFramesRequest request;
  {
    ft::UpsertFrame* world = request.add_operations()->mutable_upsert();
    world->set_name("world");
    world->set_kind(ft::FRAME_KIND_STATIC);
  }
  int64_t bytes = static_cast<int64_t>(request.ByteSizeLong());
  int64_t batches = 0, largest = 0, sent = 0, revision = 0;
  auto send = [&] {
    largest = std::max(largest, static_cast<int64_t>(request.ByteSizeLong()));
    revision = Put(stub, request, absl::StrCat("PutFrames of batch ", batches + 1));
    ++batches;
    sent += bytes;
    request.Clear();
    bytes = 0;
  };
  for (int64_t i = 0; i < tree.frames(); ++i) {
    ft::FrameOperation* op = request.add_operations();
    ft::UpsertFrame* up = op->mutable_upsert();
    up->set_name(tree.Name(i));
    up->set_parent(tree.Parent(i));
    up->set_kind(ft::FRAME_KIND_DYNAMIC);
    for (int j = 0; j < samples; ++j) AddSample(up, i, j, base);
    // The operation's bytes in the request: its own, a tag and a length prefix.
    const int64_t size = static_cast<int64_t>(op->ByteSizeLong());
    const int64_t in_request = size + 1 + (size < 128 ? 1 : size < 16384 ? 2 : 3);
    if (bytes + in_request > limit && request.operations_size() > 1) {
      ft::FrameOperation last = std::move(*op);
      request.mutable_operations()->RemoveLast();
      send();
      *request.add_operations() = std::move(last);
    }
    bytes += in_request;
  }
  if (request.operations_size() > 0) send();
  const double s = static_cast<double>(NowNs() - t0) * 1e-9;
  return {{"mode", "load"},
          {"frames", tree.frames()},
          {"parents", tree.parents()},
          {"samples_per_frame", samples},
          {"revision", revision},
          {"batches", batches},
          {"request_bytes", sent},
          {"largest_request_bytes", largest},
          {"load_s", s},
          {"samples_per_s", static_cast<double>(tree.frames()) * samples / s},
          {"stamp_base_ns", base}};
}

// utime + stime of /proc/PID/stat, clock ticks (-1 if the process has gone).
int64_t CpuTicks(int64_t pid) {
  std::ifstream in(absl::StrCat("/proc/", pid, "/stat"));
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string text = ss.str();
  const size_t close = text.rfind(')');
  if (close == std::string::npos) return -1;
  // Fields after the name: state (3), ppid (4), ... utime (14), stime (15).
  std::vector<std::string> fields = absl::StrSplit(text.substr(close + 2), ' ');
  int64_t utime = 0, stime = 0;
  if (fields.size() < 13 || !absl::SimpleAtoi(fields[11], &utime) ||
      !absl::SimpleAtoi(fields[12], &stime)) {
    return -1;
  }
  return utime + stime;
}

json Write(ft::FrameTree::Stub* stub, const Tree& tree) {
  std::vector<int64_t> pids;
  for (absl::string_view p :
       absl::StrSplit(absl::GetFlag(FLAGS_cpu_pids), ',', absl::SkipEmpty())) {
    int64_t pid = 0;
    if (!absl::SimpleAtoi(p, &pid)) Die(absl::StrCat("--cpu_pids: '", p, "'"));
    pids.push_back(pid);
  }
  const int64_t base = StampBase();
  const int64_t first_sample = absl::GetFlag(FLAGS_first_sample);
  const double rate = absl::GetFlag(FLAGS_rate);
  if (rate <= 0) Die("--rate must be > 0");
  const int64_t interval = static_cast<int64_t>(1e9 / rate);
  const int64_t warmup =
      static_cast<int64_t>(std::llround(absl::ToDoubleSeconds(absl::GetFlag(FLAGS_warmup)) * rate));
  const int64_t measured = std::max<int64_t>(
      1, static_cast<int64_t>(
             std::llround(absl::ToDoubleSeconds(absl::GetFlag(FLAGS_duration)) * rate)));
  std::vector<int64_t> before(pids.size()), after(pids.size());
  std::vector<int64_t> latencies;
  int64_t revision = 0, window_start = 0, window_end = 0, late = 0;
  const int64_t t0 = NowNs();
  for (int64_t k = 0; k < warmup + measured; ++k) {
    if (k == warmup) {
      for (size_t i = 0; i < pids.size(); ++i) before[i] = CpuTicks(pids[i]);
      window_start = NowNs();
    }
    const int64_t due = t0 + k * interval;
    if (NowNs() < due) {
      load::SleepUntilNs(due);
    } else if (NowNs() > due + interval) {
      ++late;  // behind the schedule by more than one interval
    }
    const int64_t frame = k % tree.frames();
    ft::PutFramesRequest request;
    ft::UpsertFrame* up = request.add_operations()->mutable_upsert();
    up->set_name(tree.Name(frame));
    AddSample(up, frame, first_sample + k / tree.frames(), base);
    const int64_t start = NowNs();
    revision = Put(stub, request, absl::StrCat("write ", k + 1));
    if (k >= warmup) latencies.push_back(NowNs() - start);
  }
  window_end = NowNs();
  for (size_t i = 0; i < pids.size(); ++i) after[i] = CpuTicks(pids[i]);
  const double tck = static_cast<double>(sysconf(_SC_CLK_TCK));
  json cpu = json::array();
  for (size_t i = 0; i < pids.size(); ++i) {
    cpu.push_back(before[i] < 0 || after[i] < 0
                      ? json(nullptr)
                      : json(static_cast<double>(after[i] - before[i]) / tck));
  }
  std::sort(latencies.begin(), latencies.end());
  auto pct = [&](double q) {
    return latencies.empty()
               ? 0.0
               : static_cast<double>(latencies[std::min(
                     latencies.size() - 1,
                     static_cast<size_t>(q * static_cast<double>(latencies.size())))]) *
                     1e-3;
  };
  const int64_t total = warmup + measured;
  return {{"mode", "write"},
          {"writes", measured},
          {"warmup_writes", warmup},
          {"window_s", static_cast<double>(window_end - window_start) * 1e-9},
          {"rate", rate},
          {"late_writes", late},
          {"revision", revision},
          {"cpu_pids", pids},
          {"cpu_s", cpu},
          {"clock_ticks_per_s", tck},
          {"write_p50_us", pct(0.5)},
          {"write_p99_us", pct(0.99)},
          {"next_sample", first_sample + (total + tree.frames() - 1) / tree.frames()}};
}

int Main() {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(-1);
  args.SetMaxSendMessageSize(-1);
  auto channel = grpc::CreateCustomChannel(absl::GetFlag(FLAGS_target),
                                           grpc::InsecureChannelCredentials(), args);
  std::unique_ptr<ft::FrameTree::Stub> stub = ft::FrameTree::NewStub(channel);
  const int64_t frames = absl::GetFlag(FLAGS_frames);
  if (frames < 1) Die("--frames must be >= 1");
  const Tree tree(frames);
  const std::string mode = absl::GetFlag(FLAGS_mode);
  json out;
  if (mode == "load") {
    out = Load(stub.get(), tree);
  } else if (mode == "write") {
    out = Write(stub.get(), tree);
  } else {
    Die("--mode is load or write");
  }
  std::cout << out.dump() << std::endl;
  return 0;
}

}  // namespace
}  // namespace frametree::mirror_bench

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  return frametree::mirror_bench::Main();
}
