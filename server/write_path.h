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

#include <functional>
#include <memory>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "frametree/core/frame_tree.h"
#include "store/replicated_store.h"
#include "store/store.h"
#include "store/write_job.h"
#include "store/write_queue.h"

namespace frametree::server {

class WritePath {
 public:
  using Done = store::WriteDone;
  using Check = store::WriteCheck;

  // `on_published` runs after revisions are published (wakes the watchers): inline with the
  // memory store; with a durable store on the thread that committed (the leader or the
  // committer), once for each group it published, before the group's writers are answered;
  // with a replicated store after each revision its change stream applied.
  //
  // A store this process commits to: inline (memory) or in groups (durable).
  WritePath(FrameTree* tree, store::LocalStore* store, int max_frames,
            std::function<void()> on_published);
  // A replicated store: it commits, and its change stream (started here) feeds the tree.
  WritePath(FrameTree* tree, store::ReplicatedStore* store, int max_frames,
            std::function<void()> on_published);
  // Whichever of the two `store` holds.
  WritePath(FrameTree* tree, store::Store* store, int max_frames,
            std::function<void()> on_published);
  // Drains the queue, then stops the committer (a replicated store: stops it). Every Submit
  // and SubmitExpiry must have returned, not only been answered (the server has stopped
  // calling in): a leader's last unlock may still be running after its answers.
  ~WritePath();

  // Commits `batch`; `done` gets the event, or the error (nothing applied). `check`, if
  // given, must pass on the revision the batch applies to. With a durable store the calling
  // thread may lead (see above): `done` may then run before Submit returns, on this thread.
  // `detail` (may be null) gets the tree's refusal before `done` runs (store::WriteJob::detail).
  void Submit(WriteBatch batch, Done done, Check check = nullptr, ErrorDetail* detail = nullptr);
  // Deletes the frames whose time-to-live ran out, as a revision of its own (if any).
  void SubmitExpiry(TimeNs now_ns);
  // Blocks until everything submitted so far is answered (shutdown: flush the store).
  void Flush();

 private:
  WritePath(FrameTree* tree, store::LocalStore* local, store::ReplicatedStore* replicated,
            int max_frames, std::function<void()> on_published);
  // Stages one job; returns its event, or nullptr for an expiry with nothing to expire.
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> Stage(store::WriteJob& job);
  // A caller's answer, made by whoever committed its group, once the group is durable (or
  // refused).
  struct Answer {
    Done done;
    absl::StatusOr<std::shared_ptr<const ChangeEvent>> result;
  };
  void RunCommitter();
  // Queues a durable job; leads if the queue says so (see store::WriteQueue).
  void Enqueue(store::WriteJob job, bool may_lead);
  // Commits `jobs` as one group, wakes the watchers and answers the jobs (no lock held).
  void CommitAndAnswer(std::vector<store::WriteJob>& jobs);
  // Commits a group; returns the answers of its jobs (those that have a callback) and sets
  // `*published` if it published a revision.
  std::vector<Answer> CommitGroup(std::vector<store::WriteJob>& jobs, bool* published);

  FrameTree* const tree_;
  // Exactly one is set.
  store::LocalStore* const local_;
  store::ReplicatedStore* const replicated_;
  const int max_frames_;
  const std::function<void()> on_published_;

  absl::Mutex inline_mu_;  // memory store: serialises inline commits

  store::WriteQueue queue_;  // durable store
  std::thread committer_;

  // Statistics of whoever commits (one at a time, handed over by the queue), logged when the
  // committer has stopped: revisions made durable in groups_ store transactions, and the
  // largest group.
  int64_t jobs_ = 0, groups_ = 0, largest_group_ = 0;
};

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_WRITE_PATH_H_
