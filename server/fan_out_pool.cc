#include "server/fan_out_pool.h"

namespace frametree::server {

FanOutPool::FanOutPool(int threads) {
  for (int i = 1; i < threads; ++i) workers_.push_back(std::make_unique<Worker>());
}

FanOutPool::~FanOutPool() {
  for (auto& w : workers_) {
    {
      absl::MutexLock lock(&w->mu);
      w->stopping = true;
    }
    w->thread.join();
  }
}

void FanOutPool::Run(int parts, const std::function<void(int)>& run) {
  for (int i = 1; i < parts; ++i) {
    Worker& w = *workers_[i - 1];
    absl::MutexLock lock(&w.mu);
    w.task = [&run, i] { run(i); };
  }
  run(0);
  for (int i = 1; i < parts; ++i) {
    Worker& w = *workers_[i - 1];
    absl::MutexLock lock(&w.mu);
    w.mu.Await(absl::Condition(
        +[](Worker* w) ABSL_NO_THREAD_SAFETY_ANALYSIS { return w->task == nullptr; }, &w));
  }
}

void FanOutPool::Worker::Loop() {
  absl::MutexLock lock(&mu);
  while (true) {
    mu.Await(absl::Condition(
        +[](Worker* w) ABSL_NO_THREAD_SAFETY_ANALYSIS { return w->task != nullptr || w->stopping; },
        this));
    if (task == nullptr) return;  // stopping, nothing left to run
    {
      // The caller waits for this part (and keeps what it refers to alive) until `task` is
      // reset.
      std::function<void()> run = task;
      mu.Unlock();
      run();
      mu.Lock();
    }
    task = nullptr;
  }
}

}  // namespace frametree::server
