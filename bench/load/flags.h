// The flags of frametree-load (defined, with their help, in load_main.cc) that the run loops
// and the workloads read.
#ifndef FRAMETREE_BENCH_LOAD_FLAGS_H_
#define FRAMETREE_BENCH_LOAD_FLAGS_H_

#include <string>

#include "absl/flags/declare.h"
#include "absl/flags/flag.h"
#include "absl/time/time.h"

ABSL_DECLARE_FLAG(std::string, target);
ABSL_DECLARE_FLAG(absl::Duration, duration);
ABSL_DECLARE_FLAG(absl::Duration, warmup);
ABSL_DECLARE_FLAG(int, repeats);
ABSL_DECLARE_FLAG(double, put_rate);
ABSL_DECLARE_FLAG(int, put_batch);
ABSL_DECLARE_FLAG(int, watch_streams);
ABSL_DECLARE_FLAG(double, watch_rate);
ABSL_DECLARE_FLAG(int, watch_connections);
ABSL_DECLARE_FLAG(int, mixed_processes);
ABSL_DECLARE_FLAG(int, mixed_in_flight);
ABSL_DECLARE_FLAG(double, mixed_write_rate);
ABSL_DECLARE_FLAG(int, apply_points);
ABSL_DECLARE_FLAG(int, batch_lookups);
ABSL_DECLARE_FLAG(std::string, durable_cases);
ABSL_DECLARE_FLAG(std::string, durable_echo_dir);
ABSL_DECLARE_FLAG(std::string, mixed_kind);
ABSL_DECLARE_FLAG(int, mixed_index);
ABSL_DECLARE_FLAG(std::string, scale_sizes);
ABSL_DECLARE_FLAG(std::string, scale_server);
ABSL_DECLARE_FLAG(std::string, scale_server_flags);
ABSL_DECLARE_FLAG(std::string, scale_dir);
ABSL_DECLARE_FLAG(int, scale_batch);
ABSL_DECLARE_FLAG(int, scale_writes);
ABSL_DECLARE_FLAG(int, scale_lookups);
ABSL_DECLARE_FLAG(absl::Duration, scale_settle);
ABSL_DECLARE_FLAG(absl::Duration, scale_timeout);
ABSL_DECLARE_FLAG(std::string, scale_grpcio_list);

#endif  // FRAMETREE_BENCH_LOAD_FLAGS_H_
