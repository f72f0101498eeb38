// The workloads of frametree-load (BENCHMARKS.md), each measured beside a baseline doing the
// same transport work, and what they share: the connections of one run.
#ifndef FRAMETREE_BENCH_LOAD_WORKLOADS_H_
#define FRAMETREE_BENCH_LOAD_WORKLOADS_H_

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "bench/load/echo.grpc.pb.h"
#include "bench/load/stats.h"
#include "frametree/v1/frametree.grpc.pb.h"

namespace frametree::load {

namespace fb = frametree::bench;
namespace ft = frametree::v1;

// The servers of one run and the connection (id 0) to each.
struct Env {
  std::string target, durable_target, echo, tls_target;
  std::unique_ptr<ft::FrameTree::Stub> tls_service;
  std::shared_ptr<grpc::Channel> service_channel, echo_channel;
  std::unique_ptr<ft::FrameTree::Stub> service;
  std::unique_ptr<fb::Echo::Stub> echo_stub;
  std::unique_ptr<ft::FrameTree::Stub> baseline_service;  // lookup_pair
};

// Unary calls (workloads.cc).
json LookupWorkload(Env& env);
json LookupPairWorkload(Env& env);
json BatchWorkload(Env& env);
json ApplyWorkload(Env& env);
json PutWorkload(Env& env);
json TlsWorkload(Env& env);
// WatchTransform fan-out beside Echo.Publish to as many Subscribe streams (watch_workload.cc).
json WatchWorkload(Env& env);
// Commit -> visible in --watch_streams frametree::Mirror copies on --watch_connections
// connections, beside the same Echo fan-out (watch_workload.cc).
json MirrorWorkload(Env& env);
// Client processes reading and writing at once (mixed_workload.cc).
json MixedWorkload(Env& env);
// The role --role=mixed_child: one client process of MixedWorkload; returns the exit code.
int RunMixedChild();
// Concurrent writers on the memory and durable servers and the echo Append
// (durable_workload.cc).
json DurableWorkload(Env& env);
// Servers of its own at each --scale_sizes: load, restart, list, watch, single-frame calls
// (scale_workload.cc). Needs no Env.
json ScaleWorkload();

}  // namespace frametree::load

#endif  // FRAMETREE_BENCH_LOAD_WORKLOADS_H_
