#include "server/write_path.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <string_view>
#include <utility>
#include <variant>

#include "absl/strings/str_cat.h"
#include "server/log.h"

namespace frametree::server {
namespace {

// Most writes one store transaction takes; more wait for the next group. A group never exceeds
// half the retained revisions, so a watcher that was caught up still finds every revision of
// the group when it is woken after it.
constexpr size_t kMaxGroup = 1024;

// Most frame operations queued that the submitting thread commits itself (leads); more are
// handed to the committer thread. Measured with 16 writers of one frame each (BENCHMARKS.md):
// a gRPC thread that leads its group saves the hand-off to the committer and back, 1.1-1.3x the
// calls/s. Leading 4 writers' batches of 100 frames inline measured 17-40% fewer updates/s:
// gRPC 1.51 has 2 callback threads on 2 cores, and one of them was held through staging,
// SQLite and the fsync of 400 frames.
constexpr int64_t kInlineOps = 64;

int64_t OpCount(const WriteBatch& batch) {
  return std::max<int64_t>(1, static_cast<int64_t>(batch.ops.size()));
}

}  // namespace

WritePath::WritePath(FrameTree* tree, store::Store* store, int max_frames,
                     std::function<void()> on_published)
    : tree_(tree), store_(store), max_frames_(max_frames), on_published_(std::move(on_published)) {
  // A replicated store commits remotely and feeds the tree from its change stream itself.
  replicated_ = dynamic_cast<store::ReplicatedStore*>(store_);
  if (replicated_ != nullptr) {
    replicated_->Start(tree_, max_frames_, on_published_).IgnoreError();
    return;
  }
  if (store_->durable()) {
    committer_ = std::thread([this] { RunCommitter(); });
  }
}

WritePath::~WritePath() {
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
  }
  if (replicated_ != nullptr) replicated_->Stop();
  if (committer_.joinable()) committer_.join();
  if (groups_ > 0) {
    LogInfo("write path: ", jobs_, " revisions in ", groups_, " store transactions (",
            std::round(10.0 * static_cast<double>(jobs_) / static_cast<double>(groups_)) / 10,
            " a transaction, at most ", largest_group_, ")");
  }
}

absl::Status WritePath::CheckFrameLimit(const WriteBatch& batch, const Snapshot& base) const {
  std::set<std::string_view> created;
  for (const FrameOp& op : batch.ops) {
    if (const auto* put = std::get_if<PutFrame>(&op); put != nullptr && !base.Contains(put->name)) {
      created.insert(put->name);
    }
  }
  const int64_t total = base.frame_count() + static_cast<int64_t>(created.size());
  if (total > max_frames_) {
    return absl::ResourceExhaustedError(absl::StrCat("the batch would bring the tree to ", total,
                                                     " frames, more than the server's limit of ",
                                                     max_frames_, " (--max_frames)"));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<const ChangeEvent>> WritePath::Stage(Job& job) {
  if (job.expiry) return tree_->StageExpiry(job.now_ns);
  std::shared_ptr<const Snapshot> base = tree_->staged_snapshot();
  if (job.check) {
    if (absl::Status s = job.check(*base, job.batch); !s.ok()) return s;
  }
  if (absl::Status s = CheckFrameLimit(job.batch, *base); !s.ok()) return s;
  return tree_->Stage(std::move(job.batch));
}

void WritePath::Submit(WriteBatch batch, Done done, Check check) {
  if (replicated_ != nullptr) {
    return replicated_->Submit(std::move(batch), std::move(done), std::move(check));
  }
  Job job{false, 0, std::move(batch), std::move(done), std::move(check)};
  if (!store_->durable()) {
    absl::StatusOr<std::shared_ptr<const ChangeEvent>> event;
    {
      absl::MutexLock lock(&inline_mu_);
      event = Stage(job);
      if (event.ok()) tree_->PublishStaged();
    }
    if (event.ok()) on_published_();
    job.done(std::move(event));
    return;
  }
  Enqueue(std::move(job), /*may_lead=*/true);
}

void WritePath::Enqueue(Job job, bool may_lead) {
  {
    absl::MutexLock lock(&mu_);
    ++submitted_;
    queued_ops_ += OpCount(job.batch);
    queue_.push_back(std::move(job));
    // Someone commits already (maybe this very thread, inside a done callback): the job joins
    // its next group.
    if (active_ != Active::kNone) return;
    if (!may_lead || queued_ops_ > kInlineOps) {
      active_ = Active::kCommitter;  // the committer's Await condition turns true
      return;
    }
    active_ = Active::kLeader;
  }
  Lead();
}

void WritePath::Lead() {
  while (true) {
    std::vector<Job> jobs;
    {
      absl::MutexLock lock(&mu_);
      // Decided in the same critical section that finds the queue empty: a job queued after it
      // finds no one committing, and its thread leads next.
      if (queue_.empty()) {
        active_ = Active::kNone;
        return;
      }
      if (queued_ops_ > kInlineOps) {
        active_ = Active::kCommitter;  // a big group: the committer thread takes over
        return;
      }
      TakeGroup(&jobs);
    }
    CommitAndAnswer(jobs);
  }
}

void WritePath::TakeGroup(std::vector<Job>* jobs) {
  const size_t max_group = std::clamp<size_t>(
      static_cast<size_t>(tree_->options().retained_revisions) / 2, 1, kMaxGroup);
  while (!queue_.empty() && jobs->size() < max_group) {
    queued_ops_ -= OpCount(queue_.front().batch);
    jobs->push_back(std::move(queue_.front()));
    queue_.pop_front();
  }
}

void WritePath::CommitAndAnswer(std::vector<Job>& jobs) {
  bool published = false;
  std::vector<Answer> answers = CommitGroup(jobs, &published);
  // No lock is held: a done callback (gRPC's Finish) may run a new call's handler inline, whose
  // Submit then only queues (someone is committing), and the loop around this takes it next.
  if (published) on_published_();
  for (Answer& a : answers) a.done(std::move(a.result));
  absl::MutexLock lock(&mu_);
  answered_ += static_cast<int64_t>(jobs.size());
}

void WritePath::SubmitExpiry(TimeNs now_ns) {
  if (replicated_ != nullptr) return replicated_->SubmitExpiry(now_ns);
  if (!store_->durable()) {
    bool published = false;
    {
      absl::MutexLock lock(&inline_mu_);
      absl::StatusOr<std::shared_ptr<const ChangeEvent>> event = tree_->StageExpiry(now_ns);
      if (event.ok() && *event != nullptr) {
        tree_->PublishStaged();
        published = true;
      }
    }
    if (published) on_published_();
    return;
  }
  // The sweeper never leads: a leader goes on while writes keep coming, and the next sweeps
  // would wait for it; an expiry can also delete any number of frames.
  Enqueue(Job{true, now_ns, {}, nullptr, nullptr}, /*may_lead=*/false);
}

void WritePath::Flush() {
  if (replicated_ != nullptr) return replicated_->Flush();
  if (!store_->durable()) return;
  absl::MutexLock lock(&mu_);
  struct Arg {
    WritePath* self;
    int64_t target;
  } arg{this, submitted_};
  mu_.Await(absl::Condition(
      +[](Arg* a) ABSL_NO_THREAD_SAFETY_ANALYSIS { return a->self->answered_ >= a->target; },
      &arg));
}

void WritePath::RunCommitter() {
  while (true) {
    std::vector<Job> jobs;
    {
      absl::MutexLock lock(&mu_);
      mu_.Await(absl::Condition(
          +[](WritePath* self) ABSL_NO_THREAD_SAFETY_ANALYSIS {
            return self->active_ == Active::kCommitter ||
                   (self->stopping_ && self->active_ == Active::kNone);
          },
          this));
      if (queue_.empty()) {
        active_ = Active::kNone;
        if (stopping_) return;  // everything answered
        continue;
      }
      active_ = Active::kCommitter;  // stopping with jobs queued: drain them
      TakeGroup(&jobs);
    }
    CommitAndAnswer(jobs);
  }
}

std::vector<WritePath::Answer> WritePath::CommitGroup(std::vector<Job>& jobs, bool* published) {
  std::vector<std::shared_ptr<const ChangeEvent>> events;
  std::vector<std::shared_ptr<const Snapshot>> revisions;
  std::vector<Job*> staged;
  // Jobs the tree refused. They were judged against the group's earlier jobs, so they are
  // answered only once those are durable (if the store fails, with the store's error).
  std::vector<std::pair<Job*, absl::Status>> refused;
  for (Job& job : jobs) {
    absl::StatusOr<std::shared_ptr<const ChangeEvent>> event = Stage(job);
    if (!event.ok()) {
      refused.emplace_back(&job, event.status());
      continue;
    }
    if (*event == nullptr) continue;  // an expiry that found nothing
    events.push_back(*event);
    revisions.push_back(tree_->staged_snapshot());
    staged.push_back(&job);
  }
  absl::Status durable = events.empty() ? absl::OkStatus() : store_->Append(revisions);
  if (!events.empty() && durable.ok()) {
    tree_->PublishStaged();
    *published = true;
    ++groups_;
    jobs_ += static_cast<int64_t>(events.size());
    largest_group_ = std::max(largest_group_, static_cast<int64_t>(events.size()));
  } else if (!events.empty()) {
    tree_->DiscardStaged();
  }
  std::vector<Answer> answers;
  answers.reserve(jobs.size());
  for (auto& [job, status] : refused) {
    if (job->done) {
      answers.push_back({std::move(job->done), durable.ok() || staged.empty() ? status : durable});
    }
  }
  for (size_t i = 0; i < staged.size(); ++i) {
    if (!staged[i]->done) continue;
    if (durable.ok()) {
      answers.push_back({std::move(staged[i]->done), events[i]});
    } else {
      answers.push_back({std::move(staged[i]->done), durable});
    }
  }
  return answers;
}

}  // namespace frametree::server
