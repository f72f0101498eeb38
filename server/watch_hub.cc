#include "server/watch_hub.h"

#include <algorithm>

#include "absl/strings/str_cat.h"

namespace frametree::server {

WatchHub::WatchHub(int max_watchers, int fanout_threads)
    : max_watchers_(max_watchers), pool_(std::max(1, fanout_threads)) {}

absl::Status WatchHub::Add(Watcher* watcher) {
  absl::MutexLock lock(&mu_);
  if (shutting_down_) return absl::UnavailableError("server shutting down: no new watches");
  if (static_cast<int>(watchers_.size()) >= max_watchers_) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "too many watch streams: the server's limit is ", max_watchers_, " (--max_watchers)"));
  }
  watchers_.insert(watcher);
  parts_dirty_ = true;
  return absl::OkStatus();
}

void WatchHub::Remove(Watcher* watcher) {
  absl::MutexLock lock(&mu_);
  watchers_.erase(watcher);
  parts_dirty_ = true;
  ++removers_waiting_;
  mu_.Await(absl::Condition(
      +[](WatchHub* hub) ABSL_NO_THREAD_SAFETY_ANALYSIS { return hub->walkers_ == 0; }, this));
  --removers_waiting_;
}

void WatchHub::NotifyAll() {
  {
    absl::MutexLock lock(&mu_);
    if (notifying_) {
      again_ = true;
      return;
    }
    notifying_ = true;
  }
  while (true) {
    {
      absl::MutexLock lock(&mu_);
      // Between two walks, a waiting Remove goes first (a stream of commits cannot keep it
      // waiting).
      mu_.Await(absl::Condition(
          +[](WatchHub* hub) ABSL_NO_THREAD_SAFETY_ANALYSIS { return hub->removers_waiting_ == 0; },
          this));
      again_ = false;
      if (parts_dirty_) Partition();
      ++walkers_;
    }
    // ordered_ and parts_ are written only here (by the one walking NotifyAll), so the walk
    // reads them without mu_; a watcher removed meanwhile is not deleted before it ends.
    pool_.Run(static_cast<int>(parts_.size()), [this](int part) {
      for (size_t i = parts_[part].first; i < parts_[part].second; ++i) ordered_[i]->Poke();
    });
    absl::MutexLock lock(&mu_);
    --walkers_;
    if (!again_) {
      notifying_ = false;
      return;
    }
  }
}

void WatchHub::ShutdownAll() {
  std::vector<Watcher*> all;
  {
    absl::MutexLock lock(&mu_);
    shutting_down_ = true;
    all.assign(watchers_.begin(), watchers_.end());
    ++walkers_;
  }
  const absl::Status status =
      absl::UnavailableError("server shutting down; reconnect and resume from the last revision");
  for (Watcher* w : all) w->Stop(status);
  absl::MutexLock lock(&mu_);
  --walkers_;
}

void WatchHub::RevalidateAll() {
  std::vector<Watcher*> all;
  {
    absl::MutexLock lock(&mu_);
    all.assign(watchers_.begin(), watchers_.end());
    ++walkers_;
  }
  for (Watcher* w : all) w->Revalidate();
  absl::MutexLock lock(&mu_);
  --walkers_;
}

int WatchHub::count() {
  absl::MutexLock lock(&mu_);
  return static_cast<int>(watchers_.size());
}

void WatchHub::Partition() {
  ordered_.assign(watchers_.begin(), watchers_.end());
  parts_.clear();
  const size_t n = ordered_.size();
  const size_t threads = static_cast<size_t>(pool_.threads());
  size_t begin = 0;
  for (size_t t = 1; t < threads && begin < n; ++t) {
    // This part ends at the connection boundary nearest to its ideal end.
    const size_t ideal = begin + (n - begin) / (threads - t + 1);
    auto distance = [ideal](size_t i) { return i > ideal ? i - ideal : ideal - i; };
    size_t end = n;  // none found yet
    for (size_t i = begin + 1; i < n; ++i) {
      if (ordered_[i - 1]->connection() == ordered_[i]->connection()) continue;
      if (end == n || distance(i) < distance(end)) end = i;
      if (i >= ideal) break;
    }
    if (end == n) break;  // one connection left: it stays on one thread
    parts_.emplace_back(begin, end);
    begin = end;
  }
  if (begin < n || parts_.empty()) parts_.emplace_back(begin, n);
  parts_dirty_ = false;
}

}  // namespace frametree::server
