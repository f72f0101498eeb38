#include "bench/load/workloads.h"

#include <cmath>
#include <cstdio>
#include <functional>
#include <string>

#include "absl/strings/str_cat.h"
#include "bench/load/calls.h"
#include "bench/load/chain.h"
#include "bench/load/flags.h"
#include "bench/load/loops.h"
#include "bench/load/repeats.h"

namespace frametree::load {
namespace {

// Unary Lookups of `request` on `stub`, n in flight.
std::function<json(int)> LookupsOn(ft::FrameTree::Stub* stub, const ft::LookupRequest* request) {
  return [stub, request](int in_flight) {
    return RunClosed(in_flight,
                     UnaryIssue(stub, &ft::FrameTree::Stub::async_interface::Lookup, request));
  };
}

// One Paired row of items/s at 1 and 2 in flight: `ours` beside Echo.EchoDoubles of `doubles`,
// `n` items a call; `label` and the units name them on stderr.
json EchoDoublesRows(Env& env, const Issue& ours, const fb::Doubles* doubles, int n,
                     const char* per_call_field, const std::string& baseline, const char* label,
                     const char* ours_unit, const char* echo_unit) {
  const Issue echo =
      UnaryIssue(env.echo_stub.get(), &fb::Echo::Stub::async_interface::EchoDoubles, doubles);
  json rows = json::array();
  for (int in_flight : {1, 2}) {
    json row = Paired([&] { return RunClosed(in_flight, ours, n); },
                      [&] { return RunClosed(in_flight, echo, n); }, "items_per_s", baseline);
    row[per_call_field] = n;
    row["in_flight"] = in_flight;
    std::fprintf(stderr, "%s in_flight=%d: %.0f %s vs echo %.0f%s\n", label, in_flight,
                 row["service"]["items_per_s"].get<double>(), ours_unit,
                 row["echo"]["items_per_s"].get<double>(), echo_unit);
    rows.push_back(row);
  }
  return rows;
}

}  // namespace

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
  return EchoDoublesRows(
      env,
      UnaryIssue(env.service.get(), &ft::FrameTree::Stub::async_interface::LookupBatch, &request),
      &doubles, n, "lookups_per_call",
      absl::StrCat("Echo.EchoDoubles of ", n, " x 8 packed doubles both ways"), "batch",
      "lookups/s", " items/s");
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
  return EchoDoublesRows(
      env, UnaryIssue(env.service.get(), &ft::FrameTree::Stub::async_interface::Apply, &request),
      &doubles, n, "points_per_call",
      absl::StrCat("Echo.EchoDoubles of the same ", 3 * n, " packed doubles"), "apply", "points/s",
      "/s");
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

// Unary Lookup over TLS beside the same Lookup in plaintext (both servers --store=memory, the
// same tree), alternately, at the same concurrency on one connection each.
json TlsWorkload(Env& env) {
  if (env.tls_service == nullptr) return json::array();
  const ft::LookupRequest request = ChainLookup(kChainDepth, 0);
  return InFlightRows("tls lookup", {1, 16, 64}, LookupsOn(env.tls_service.get(), &request),
                      LookupsOn(env.service.get(), &request),
                      "plaintext Lookup on --target (same build, --store=memory), same in flight");
}

}  // namespace frametree::load
