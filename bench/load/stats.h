// What frametree-load reports of a run: latency percentiles and rates of the calls in its
// window, and the medians and ratios over repeated runs.
#ifndef FRAMETREE_BENCH_LOAD_STATS_H_
#define FRAMETREE_BENCH_LOAD_STATS_H_

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace frametree::load {

using json = nlohmann::json;

// The q-quantile of `v` (reordered in place); 0 if empty.
double Percentile(std::vector<int64_t>& v, double q);

// Latencies and counts of the calls that complete inside [begin, end) (or, with `by_start`,
// that were started, i.e. scheduled, inside it: the open loop).
class Recorder {
 public:
  Recorder(int64_t begin_ns, int64_t end_ns, bool by_start = false)
      : begin_(begin_ns), end_(end_ns), by_start_(by_start) {}
  void Record(int64_t start_ns, int64_t end_ns, const grpc::Status& status);
  int64_t end_ns() const { return end_; }
  // calls/s, items/s (items_per_call each), p50/p99/max in µs, errors.
  json Summary(double items_per_call = 1);

 private:
  const int64_t begin_, end_;
  const bool by_start_;
  std::mutex mu_;
  std::vector<int64_t> latencies_;
  int64_t errors_ = 0;
  std::string first_error_;
};

// service[field] / baseline[field], or null when the baseline's is 0.
json Ratio(const json& service, const json& baseline, const char* field);
// The run with the median `field` of `runs` (the upper median of an even count).
json MedianRun(const std::vector<json>& runs, const char* field);
// Every run's `field`, in run order.
json EachRun(const std::vector<json>& runs, const char* field);
// The (upper) median of `v`; 0 if empty.
double MedianOf(std::vector<double> v);
// Each repeat's ratio a[i] / b[i] of `field`, for the repeats both sides ran (a zero baseline's
// repeat is left out).
std::vector<double> RepeatRatios(const std::vector<json>& a, const std::vector<json>& b,
                                 const char* field);

}  // namespace frametree::load

#endif  // FRAMETREE_BENCH_LOAD_STATS_H_
