#include <cstdio>
#include <cstdlib>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "bench/load/calls.h"
#include "bench/load/chain.h"
#include "bench/load/flags.h"
#include "bench/load/loops.h"
#include "bench/load/repeats.h"
#include "bench/load/workloads.h"

namespace frametree::load {
namespace {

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

// `writers` clients, each on its own connection with one call in flight, each PutFrames
// carrying `batch` updates of the writer's own frames.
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

}  // namespace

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
    // --repeats runs of each store in turn, and of the echo's Append answered at once and after
    // a group fdatasync (with --durable_echo_dir). Each side's median run is kept; the p99 judged
    // is the median of the durable runs' p99s, the ratio the median of the repeats' ratios.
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

}  // namespace frametree::load
