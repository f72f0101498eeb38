#include "bench/load/loops.h"

#include "bench/load/clock.h"
#include "bench/load/flags.h"

namespace frametree::load {

Window NextWindow() {
  const int64_t begin = NowNs() + absl::ToInt64Nanoseconds(absl::GetFlag(FLAGS_warmup));
  return {begin, begin + absl::ToInt64Nanoseconds(absl::GetFlag(FLAGS_duration))};
}

void ClosedLoop::Start(int in_flight) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    live_ += in_flight;
  }
  for (int i = 0; i < in_flight; ++i) Launch();
}

void ClosedLoop::Wait() {
  std::unique_lock<std::mutex> lock(mu_);
  cv_.wait(lock, [this] { return live_ == 0; });
}

void ClosedLoop::Launch() {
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

json RunClosed(int in_flight, const Issue& issue, double items_per_call) {
  const Window w = NextWindow();
  Recorder recorder(w.begin, w.end);
  ClosedLoop loop(issue, &recorder);
  loop.Start(in_flight);
  loop.Wait();
  json j = recorder.Summary(items_per_call);
  j["in_flight"] = in_flight;
  return j;
}

json RunOpenLoop(double rate, const Issue& issue, int max_outstanding, double items_per_call) {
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

}  // namespace frametree::load
