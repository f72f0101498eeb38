#include <cstdint>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "bench/load/calls.h"
#include "bench/load/chain.h"
#include "bench/load/child_process.h"
#include "bench/load/flags.h"
#include "bench/load/loops.h"
#include "bench/load/workloads.h"

namespace frametree::load {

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

namespace {

// One mixed run: --mixed_processes client processes against `address` (`kind`: service or
// echo), their figures summed (rates) or maxed (latencies).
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

}  // namespace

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

}  // namespace frametree::load
