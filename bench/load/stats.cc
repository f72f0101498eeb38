#include "bench/load/stats.h"

#include <algorithm>
#include <cstddef>

#include "absl/strings/str_cat.h"

namespace frametree::load {

double Percentile(std::vector<int64_t>& v, double q) {
  if (v.empty()) return 0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return static_cast<double>(v[k]);
}

void Recorder::Record(int64_t start_ns, int64_t end_ns, const grpc::Status& status) {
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

json Recorder::Summary(double items_per_call) {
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

json Ratio(const json& service, const json& baseline, const char* field) {
  const double b = baseline.value(field, 0.0);
  return b > 0 ? json(service.value(field, 0.0) / b) : json(nullptr);
}

json MedianRun(const std::vector<json>& runs, const char* field) {
  std::vector<json> sorted = runs;
  std::sort(sorted.begin(), sorted.end(), [field](const json& a, const json& b) {
    return a.value(field, 0.0) < b.value(field, 0.0);
  });
  return sorted[sorted.size() / 2];
}

json EachRun(const std::vector<json>& runs, const char* field) {
  json each = json::array();
  for (const json& r : runs) each.push_back(r.value(field, 0.0));
  return each;
}

double MedianOf(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

std::vector<double> RepeatRatios(const std::vector<json>& a, const std::vector<json>& b,
                                 const char* field) {
  std::vector<double> ratios;
  for (size_t i = 0; i < a.size() && i < b.size(); ++i) {
    const json ratio = Ratio(a[i], b[i], field);
    if (ratio.is_number()) ratios.push_back(ratio.get<double>());
  }
  return ratios;
}

}  // namespace frametree::load
