#include "server/write_path.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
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
    responder_ = std::thread([this] { RunResponder(); });
  }
}

WritePath::~WritePath() {
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
  }
  if (replicated_ != nullptr) replicated_->Stop();
  if (committer_.joinable()) committer_.join();
  {
    absl::MutexLock lock(&answers_mu_);
    committer_done_ = true;
  }
  if (responder_.joinable()) responder_.join();
  if (groups_ > 0) {
    LogInfo("write path: ", jobs_, " revisions in ", groups_, " store transactions (",
            std::round(10.0 * static_cast<double>(jobs_) / static_cast<double>(groups_)) / 10,
            " a transaction, at most ", largest_group_, "), ", syncs_, " syncs");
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
    if (absl::Status s = job.check(*base); !s.ok()) return s;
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
  absl::MutexLock lock(&mu_);
  ++submitted_;
  queue_.push_back(std::move(job));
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
  absl::MutexLock lock(&mu_);
  ++submitted_;
  queue_.push_back(Job{true, now_ns, {}, nullptr, nullptr});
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

size_t WritePath::MaxGroup() const {
  return std::clamp<size_t>(static_cast<size_t>(tree_->options().retained_revisions) / 2, 1,
                            kMaxGroup);
}

void WritePath::RunCommitter() {
  while (true) {
    std::vector<Job> jobs;
    {
      absl::MutexLock lock(&mu_);
      mu_.Await(absl::Condition(
          +[](WritePath* self)
               ABSL_NO_THREAD_SAFETY_ANALYSIS { return !self->queue_.empty() || self->stopping_; },
          this));
      if (queue_.empty()) return;  // stopping, and everything answered
      const size_t max_group = MaxGroup();
      while (!queue_.empty() && jobs.size() < max_group) {
        jobs.push_back(std::move(queue_.front()));
        queue_.pop_front();
      }
    }
    Written written = WriteGroup(jobs);
    absl::MutexLock lock(&answers_mu_);
    written_.push_back(std::move(written));
    // At most one written group waits for a sync: the writes arriving meanwhile form the next
    // group, written while the responder syncs this one (one transaction per sync, as large as
    // the writers make it).
    answers_mu_.Await(absl::Condition(
        +[](WritePath* self) ABSL_NO_THREAD_SAFETY_ANALYSIS { return self->written_.empty(); },
        this));
  }
}

void WritePath::RunResponder() {
  while (true) {
    std::deque<Written> groups;
    {
      absl::MutexLock lock(&answers_mu_);
      answers_mu_.Await(absl::Condition(
          +[](WritePath* self) ABSL_NO_THREAD_SAFETY_ANALYSIS {
            return !self->written_.empty() || self->committer_done_;
          },
          this));
      if (written_.empty()) return;  // the committer has stopped, and everything is answered
      groups.swap(written_);
    }
    // One sync makes every group taken durable: each was written before it was queued here.
    if (std::any_of(groups.begin(), groups.end(),
                    [](const Written& w) { return w.last_revision > 0; })) {
      if (absl::Status synced = store_->SyncAppended(); !synced.ok()) {
        // The revisions are in the store's log but may not be on disk: neither publishing nor
        // refusing them would be true. Stop, as a crash would; a restart serves what the
        // store holds, and no write was acknowledged that is not durable.
        LogError("the store could not make written revisions durable (", synced.message(),
                 "); stopping the server: a restart serves what the store holds");
        std::abort();
      }
      ++syncs_;
    }
    // Publishes, wakes the watchers (off the committer thread: a fan-out to many streams takes
    // a while) and answers the writers, at most MaxGroup() jobs per wake-up, so that a watcher
    // that was caught up still finds every revision it is woken for.
    const size_t max_group = MaxGroup();
    for (size_t first = 0; first < groups.size();) {
      size_t end = first;
      int64_t jobs = 0, last_revision = 0;
      do {
        jobs += groups[end].jobs;
        last_revision = std::max(last_revision, groups[end].last_revision);
        ++end;
      } while (end < groups.size() && jobs + groups[end].jobs <= static_cast<int64_t>(max_group));
      if (last_revision > 0) {
        tree_->PublishStagedThrough(last_revision);
        on_published_();
      }
      for (size_t g = first; g < end; ++g) {
        for (Answer& a : groups[g].answers) a.done(std::move(a.result));
      }
      first = end;
      absl::MutexLock lock(&mu_);
      answered_ += jobs;
    }
  }
}

WritePath::Written WritePath::WriteGroup(std::vector<Job>& jobs) {
  std::vector<std::shared_ptr<const ChangeEvent>> events;
  std::vector<std::shared_ptr<const Snapshot>> revisions;
  std::vector<Job*> staged;
  // Jobs the tree refused. They were judged against earlier jobs, so they are answered only
  // once those are durable (if this group's write fails, with the store's error).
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
  absl::Status stored = events.empty() ? absl::OkStatus() : store_->AppendUnsynced(revisions);
  Written written;
  written.jobs = static_cast<int64_t>(jobs.size());
  if (!events.empty() && stored.ok()) {
    // Sealed: the responder publishes the group once synced, and a failure of a later
    // group's write (the earlier groups may still be staged, waiting for their sync) discards
    // only that group's revisions.
    tree_->MarkStaged();
    written.last_revision = events.back()->revision;
    ++groups_;
    jobs_ += static_cast<int64_t>(events.size());
    largest_group_ = std::max(largest_group_, static_cast<int64_t>(events.size()));
  } else if (!events.empty()) {
    tree_->DiscardStaged();
  }
  std::vector<Answer>& answers = written.answers;
  answers.reserve(jobs.size());
  for (auto& [job, status] : refused) {
    if (job->done) {
      answers.push_back({std::move(job->done), stored.ok() || staged.empty() ? status : stored});
    }
  }
  for (size_t i = 0; i < staged.size(); ++i) {
    if (!staged[i]->done) continue;
    if (stored.ok()) {
      answers.push_back({std::move(staged[i]->done), events[i]});
    } else {
      answers.push_back({std::move(staged[i]->done), stored});
    }
  }
  return written;
}

}  // namespace frametree::server
