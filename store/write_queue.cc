#include "store/write_queue.h"

#include <algorithm>
#include <utility>

namespace frametree::store {
namespace {

int64_t OpCount(const WriteJob& job) {
  return std::max<int64_t>(1, static_cast<int64_t>(job.batch.ops.size()));
}

}  // namespace

WriteQueue::Pushed WriteQueue::Push(WriteJob job, bool may_lead) {
  {
    absl::MutexLock lock(&mu_);
    if (!stopped_) {
      if (job.expiry && options_.coalesce_expiries && expiry_queued_) return Pushed::kRefused;
      ++submitted_;
      queued_ops_ += OpCount(job);
      if (job.expiry) expiry_queued_ = true;
      queue_.push_back(std::move(job));
      // Someone commits already (maybe this very thread, inside a done callback): the job
      // joins its next group.
      if (active_ != Active::kNone) return Pushed::kQueued;
      if (!may_lead || queued_ops_ > options_.max_leader_ops) {
        active_ = Active::kCommitter;  // the committer's wait ends
        return Pushed::kQueued;
      }
      active_ = Active::kLeader;
      return Pushed::kLead;
    }
  }
  if (job.done) job.done(absl::UnavailableError("server shutting down"));
  return Pushed::kRefused;
}

bool WriteQueue::TakeToLead(std::vector<WriteJob>* group) {
  absl::MutexLock lock(&mu_);
  // Decided in the same critical section that finds the queue empty: a job pushed after it
  // finds no one committing, and its thread leads next.
  if (queue_.empty()) {
    active_ = Active::kNone;
    return false;
  }
  if (queued_ops_ > options_.max_leader_ops) {
    active_ = Active::kCommitter;  // a big group: the committer thread takes over
    return false;
  }
  TakeGroup(group);
  return true;
}

bool WriteQueue::TakeToCommit(std::vector<WriteJob>* group) {
  absl::MutexLock lock(&mu_);
  while (true) {
    mu_.Await(absl::Condition(
        +[](WriteQueue* self) ABSL_NO_THREAD_SAFETY_ANALYSIS {
          return self->active_ == Active::kCommitter ||
                 (self->stopped_ && self->active_ == Active::kNone);
        },
        this));
    if (queue_.empty()) {
      active_ = Active::kNone;
      if (stopped_) return false;  // everything handed out
      continue;
    }
    active_ = Active::kCommitter;  // stopped with jobs queued: hand them out
    TakeGroup(group);
    return true;
  }
}

void WriteQueue::TakeGroup(std::vector<WriteJob>* group) {
  while (!queue_.empty() && group->size() < options_.max_group) {
    WriteJob& job = queue_.front();
    queued_ops_ -= OpCount(job);
    if (job.expiry) expiry_queued_ = false;
    group->push_back(std::move(job));
    queue_.pop_front();
  }
}

void WriteQueue::Answered(int64_t jobs) {
  absl::MutexLock lock(&mu_);
  answered_ += jobs;
}

void WriteQueue::Flush(absl::Duration timeout) {
  absl::MutexLock lock(&mu_);
  struct Arg {
    WriteQueue* self;
    int64_t target;
  } arg{this, submitted_};
  mu_.AwaitWithTimeout(
      absl::Condition(
          +[](Arg* a) ABSL_NO_THREAD_SAFETY_ANALYSIS { return a->self->answered_ >= a->target; },
          &arg),
      timeout);
}

void WriteQueue::Stop() {
  absl::MutexLock lock(&mu_);
  stopped_ = true;
}

}  // namespace frametree::store
