// The one way writes reach the tree: limits, staging on the frame tree, durability in the
// store, publication, and waking the watchers, in that order.
//
// With a durable store, writes are committed in groups (group commit: concurrent writers share
// one fsync), one group at a time. Whoever commits takes every write queued meanwhile, stages
// them one after another on the tree, makes them durable in one store transaction, then
// publishes them, wakes the watchers and answers each caller itself; the writes that arrive
// meanwhile form the next group. Who commits (leader/follower):
//   - a Submit that finds no one committing and at most kInlineOps frame operations queued
//     leads: its own thread (a gRPC callback thread) commits groups until the queue is empty,
//     then returns. Other Submits meanwhile only queue.
//   - bigger groups, and the TTL sweeper's expiries, are handed to the committer thread, which
//     commits until the queue is empty.
// A store failure discards the staged revisions: the served tree stays equal to the stored one.
// With the memory store a write commits inline. Callers are answered through a callback: gRPC
// reactions may submit here, and a Submit made inside a done callback only queues. A leading
// Submit returns once the queue is empty (it waits for the store meanwhile); all others return
// at once.
#ifndef FRAMETREE_SERVER_WRITE_PATH_H_
#define FRAMETREE_SERVER_WRITE_PATH_H_

#include <deque>
#include <functional>
#include <memory>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "frametree/core/frame_tree.h"
#include "store/store.h"

namespace frametree::server {

class WritePath {
 public:
  using Done = std::function<void(absl::StatusOr<std::shared_ptr<const ChangeEvent>>)>;
  // Runs on the revision a batch is staged on, just before it is staged; an error refuses the
  // batch (e.g. a recursive delete reaching frames its caller may not write).
  // It may complete the batch from `base` (fields a request left to keep their stored value).
  using Check = std::function<absl::Status(const Snapshot& base, WriteBatch& batch)>;

  // `on_published` runs after revisions are published (wakes the watchers): inline with the
  // memory store; with a durable store on the thread that committed (the leader or the
  // committer), once for each group it published, before the group's writers are answered.
  WritePath(FrameTree* tree, store::Store* store, int max_frames,
            std::function<void()> on_published);
  // Drains the queue, then stops the committer. Every Submit and SubmitExpiry must have
  // returned, not only been answered (the server has stopped calling in): a leader's last
  // unlock may still be running after its answers.
  ~WritePath();

  // Commits `batch`; `done` gets the event, or the error (nothing applied). `check`, if
  // given, must pass on the revision the batch applies to. With a durable store the calling
  // thread may lead (see above): `done` may then run before Submit returns, on this thread.
  void Submit(WriteBatch batch, Done done, Check check = nullptr);
  // Deletes the frames whose time-to-live ran out, as a revision of its own (if any).
  void SubmitExpiry(TimeNs now_ns);
  // Blocks until everything submitted so far is answered (shutdown: flush the store).
  void Flush();

 private:
  struct Job {
    bool expiry = false;
    TimeNs now_ns = 0;
    WriteBatch batch;
    Done done;
    Check check;
  };
  absl::Status CheckFrameLimit(const WriteBatch& batch, const Snapshot& base) const;
  // Stages one job; returns its event, or nullptr for an expiry with nothing to expire.
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> Stage(Job& job);
  // A caller's answer, made by whoever committed its group, once the group is durable (or
  // refused).
  struct Answer {
    Done done;
    absl::StatusOr<std::shared_ptr<const ChangeEvent>> result;
  };
  // Who commits: no one, a submitting thread (the leader) or the committer thread; at most one
  // at a time, so groups are committed in order.
  enum class Active { kNone, kLeader, kCommitter };
  void RunCommitter();
  // Queues a durable job; if no one commits, leads when `may_lead` and the queue is small,
  // else hands the queue to the committer thread.
  void Enqueue(Job job, bool may_lead);
  // Commits groups on the calling thread until the queue is empty or too big (then hands off).
  void Lead();
  // Moves the next group (at most kMaxGroup jobs, half the retained revisions) out of the queue.
  void TakeGroup(std::vector<Job>* jobs) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Commits `jobs` as one group, wakes the watchers and answers the jobs (no lock held).
  void CommitAndAnswer(std::vector<Job>& jobs);
  // Commits a group; returns the answers of its jobs (those that have a callback) and sets
  // `*published` if it published a revision.
  std::vector<Answer> CommitGroup(std::vector<Job>& jobs, bool* published);

  FrameTree* const tree_;
  store::Store* const store_;
  store::ReplicatedStore* replicated_ = nullptr;  // set when store_ is one (etcd)
  const int max_frames_;
  const std::function<void()> on_published_;

  absl::Mutex inline_mu_;  // memory store: serialises inline commits

  absl::Mutex mu_;
  std::deque<Job> queue_ ABSL_GUARDED_BY(mu_);
  int64_t submitted_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t answered_ ABSL_GUARDED_BY(mu_) = 0;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  Active active_ ABSL_GUARDED_BY(mu_) = Active::kNone;
  int64_t queued_ops_ ABSL_GUARDED_BY(mu_) = 0;  // frame operations in queue_ (an expiry: 1)
  std::thread committer_;

  // Statistics of whoever commits (one at a time, handed over under mu_), logged when the
  // committer has stopped: revisions made durable in groups_ store transactions, and the
  // largest group.
  int64_t jobs_ = 0, groups_ = 0, largest_group_ = 0;
};

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_WRITE_PATH_H_
