#include "server/revision_waiters.h"

#include <algorithm>
#include <utility>

#include "absl/time/clock.h"

namespace frametree::server {

RevisionWaiters::RevisionWaiters(std::function<int64_t()> revision)
    : revision_(std::move(revision)), timer_([this] { TimerLoop(); }) {}

RevisionWaiters::~RevisionWaiters() {
  Shutdown();
  timer_.join();
}

void RevisionWaiters::RunAt(int64_t revision, absl::Time deadline, Run run) {
  {
    absl::MutexLock lock(&mu_);
    // Notify() takes mu_ after the tree published a revision, so a revision published before
    // this check is seen here and one published after it finds the read parked.
    if (!stopping_ && revision_() < revision && absl::Now() < deadline) {
      parked_.emplace(revision, Parked{deadline, std::move(run)});
      ++changes_;
      return;
    }
  }
  std::move(run)();
}

void RevisionWaiters::Notify() {
  // Only wakes the timer thread, which runs what is due: the caller is the thread that applies
  // revisions (a replica's follower, sometimes under its store's locks), and a parked read may
  // be a whole LookupBatch.
  absl::MutexLock lock(&mu_);
  if (!parked_.empty()) ++changes_;
}

void RevisionWaiters::Shutdown() {
  std::vector<Run> due;
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
    TakeDueLocked(0, absl::InfinitePast(), true, &due);
  }
  for (Run& r : due) std::move(r)();
}

int RevisionWaiters::parked() const {
  absl::MutexLock lock(&mu_);
  return static_cast<int>(parked_.size());
}

void RevisionWaiters::TakeDueLocked(int64_t revision, absl::Time now, bool all,
                                    std::vector<Run>* due) {
  for (auto it = parked_.begin(); it != parked_.end();) {
    if (all || it->first <= revision || it->second.deadline <= now) {
      due->push_back(std::move(it->second.run));
      it = parked_.erase(it);
    } else {
      ++it;
    }
  }
}

void RevisionWaiters::TimerLoop() {
  mu_.Lock();
  while (!stopping_) {
    // What is due first (a Notify() or a deadline may have come while the last ones ran), then
    // wait for the next deadline or a change, with mu_ held from the check to the wait.
    std::vector<Run> due;
    TakeDueLocked(revision_(), absl::Now(), false, &due);
    if (!due.empty()) {
      mu_.Unlock();
      for (Run& r : due) std::move(r)();
      mu_.Lock();
      continue;
    }
    absl::Time next = absl::InfiniteFuture();
    for (const auto& [revision, parked] : parked_) next = std::min(next, parked.deadline);
    const int64_t seen = changes_;
    auto changed = [this, seen]()
                       ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return stopping_ || changes_ != seen; };
    mu_.AwaitWithDeadline(absl::Condition(&changed), next);
  }
  mu_.Unlock();
}

}  // namespace frametree::server
