#include "server/write_path.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "server/log.h"

namespace frametree::server {
namespace {

// Most writes one store transaction takes; more wait for the next group. A group never exceeds
// half the retained revisions, so a watcher that was caught up still finds every revision of
// the group when it is woken after it.
constexpr size_t kMaxGroup = 1024;

// Most frame operations queued that the submitting thread commits itself (leads); more are
// handed to the committer thread. Leading saves small writes the hand-off to the committer
// and back; a big batch would hold one of gRPC's few callback threads through staging and the
// store's fsync (BENCHMARKS.md).
constexpr int64_t kInlineOps = 64;

store::WriteQueue::Options QueueOptions(const FrameTree& tree) {
  store::WriteQueue::Options options;
  options.max_group =
      std::clamp<size_t>(static_cast<size_t>(tree.options().retained_revisions) / 2, 1, kMaxGroup);
  options.max_leader_ops = kInlineOps;
  return options;
}

}  // namespace

WritePath::WritePath(FrameTree* tree, store::LocalStore* store, int max_frames,
                     std::function<void()> on_published)
    : WritePath(tree, store, nullptr, max_frames, std::move(on_published)) {}

WritePath::WritePath(FrameTree* tree, store::ReplicatedStore* store, int max_frames,
                     std::function<void()> on_published)
    : WritePath(tree, nullptr, store, max_frames, std::move(on_published)) {}

WritePath::WritePath(FrameTree* tree, store::Store* store, int max_frames,
                     std::function<void()> on_published)
    : WritePath(tree, store->local(), store->replicated(), max_frames, std::move(on_published)) {}

WritePath::WritePath(FrameTree* tree, store::LocalStore* local, store::ReplicatedStore* replicated,
                     int max_frames, std::function<void()> on_published)
    : tree_(tree),
      local_(local),
      replicated_(replicated),
      max_frames_(max_frames),
      on_published_(std::move(on_published)),
      queue_(QueueOptions(*tree)) {
  if (replicated_ != nullptr) {
    replicated_->Start(tree_, max_frames_, on_published_).IgnoreError();
    return;
  }
  if (local_->durable()) {
    committer_ = std::thread([this] { RunCommitter(); });
  }
}

WritePath::~WritePath() {
  queue_.Stop();
  if (replicated_ != nullptr) replicated_->Stop();
  if (committer_.joinable()) committer_.join();
  if (groups_ > 0) {
    LogInfo("write path: ", jobs_, " revisions in ", groups_, " store transactions (",
            std::round(10.0 * static_cast<double>(jobs_) / static_cast<double>(groups_)) / 10,
            " a transaction, at most ", largest_group_, ")");
  }
}

absl::StatusOr<std::shared_ptr<const ChangeEvent>> WritePath::Stage(store::WriteJob& job) {
  if (job.expiry) return tree_->StageExpiry(job.now_ns);
  return store::StageWrite(*tree_, std::move(job.batch), job.check, max_frames_, job.detail);
}

void WritePath::Submit(WriteBatch batch, Done done, Check check, ErrorDetail* detail) {
  if (replicated_ != nullptr) {
    return replicated_->Submit(std::move(batch), std::move(done), std::move(check), detail);
  }
  store::WriteJob job{false, 0, std::move(batch), std::move(done), std::move(check), detail};
  if (!local_->durable()) {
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

void WritePath::Enqueue(store::WriteJob job, bool may_lead) {
  if (queue_.Push(std::move(job), may_lead) != store::WriteQueue::Pushed::kLead) return;
  // Commits groups on this thread until the queue is empty or too big (then handed off).
  std::vector<store::WriteJob> jobs;
  while (queue_.TakeToLead(&jobs)) {
    CommitAndAnswer(jobs);
    jobs.clear();
  }
}

void WritePath::CommitAndAnswer(std::vector<store::WriteJob>& jobs) {
  bool published = false;
  std::vector<Answer> answers = CommitGroup(jobs, &published);
  // No lock is held: a done callback (gRPC's Finish) may run a new call's handler inline, whose
  // Submit then only queues (someone is committing), and the loop around this takes it next.
  if (published) on_published_();
  for (Answer& a : answers) a.done(std::move(a.result));
  queue_.Answered(static_cast<int64_t>(jobs.size()));
}

void WritePath::SubmitExpiry(TimeNs now_ns) {
  if (replicated_ != nullptr) return replicated_->SubmitExpiry(now_ns);
  if (!local_->durable()) {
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
  Enqueue(store::WriteJob{true, now_ns, {}, nullptr, nullptr}, /*may_lead=*/false);
}

void WritePath::Flush() {
  if (replicated_ != nullptr) return replicated_->Flush();
  if (!local_->durable()) return;
  queue_.Flush(absl::InfiniteDuration());
}

void WritePath::RunCommitter() {
  std::vector<store::WriteJob> jobs;
  while (queue_.TakeToCommit(&jobs)) {
    CommitAndAnswer(jobs);
    jobs.clear();
  }
}

std::vector<WritePath::Answer> WritePath::CommitGroup(std::vector<store::WriteJob>& jobs,
                                                      bool* published) {
  std::vector<std::shared_ptr<const ChangeEvent>> events;
  std::vector<std::shared_ptr<const Snapshot>> revisions;
  std::vector<store::WriteJob*> staged;
  // Jobs the tree refused. They were judged against the group's earlier jobs, so they are
  // answered only once those are durable (if the store fails, with the store's error).
  std::vector<std::pair<store::WriteJob*, absl::Status>> refused;
  for (store::WriteJob& job : jobs) {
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
  absl::Status durable = events.empty() ? absl::OkStatus() : local_->Append(revisions);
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
    if (!job->done) continue;
    if (durable.ok() || staged.empty()) {
      answers.push_back({std::move(job->done), status});
    } else {
      if (job->detail != nullptr) *job->detail = ErrorDetail();  // the store's error instead
      answers.push_back({std::move(job->done), durable});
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
