// The one way writes reach the tree: limits, staging on the frame tree, durability in the
// store, publication, and waking the watchers, in that order.
//
// With a durable store a single committer thread takes every write queued meanwhile, stages
// them one after another on the tree, makes them durable in one store transaction (group
// commit: concurrent writers share one fsync), then publishes them, wakes the watchers and
// answers each caller itself; the writes that arrive meanwhile form the next group.
// A store failure discards the staged revisions: the served tree stays equal to the stored one.
// With the memory store a write commits inline. Callers are answered through a callback, never
// blocked: gRPC reactions may submit here.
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
  using Check = std::function<absl::Status(const Snapshot& base)>;

  // `on_published` runs after revisions are published (wakes the watchers): inline with the
  // memory store; with a durable store on the committer thread, once for each group it
  // published, before the group's writers are answered.
  WritePath(FrameTree* tree, store::Store* store, int max_frames,
            std::function<void()> on_published);
  ~WritePath();  // drains the queue, then stops the committer

  // Commits `batch`; `done` gets the event, or the error (nothing applied). `check`, if
  // given, must pass on the revision the batch applies to.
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
  // A caller's answer, made by the committer once its group is durable (or refused).
  struct Answer {
    Done done;
    absl::StatusOr<std::shared_ptr<const ChangeEvent>> result;
  };
  void RunCommitter();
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
  std::thread committer_;

  // Statistics of the committer thread, logged when it has stopped: revisions made durable
  // in groups_ store transactions, and the largest group.
  int64_t jobs_ = 0, groups_ = 0, largest_group_ = 0;
};

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_WRITE_PATH_H_
