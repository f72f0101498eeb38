// The one way writes reach the tree: limits, staging on the frame tree, durability in the
// store, publication, and waking the watchers, in that order.
//
// With a durable store, writes go through a two-stage pipeline (group commit):
// - a committer thread takes every write queued meanwhile, stages them one after another on
//   the tree and writes them to the store in one transaction without waiting for the disk
//   (Store::AppendUnsynced), then hands the group to
// - a responder thread, which makes every group written so far durable with one sync
//   (Store::SyncAppended: fdatasync), then publishes them, wakes the watchers and answers
//   each caller (finishing a gRPC call costs tens of microseconds).
// While the responder syncs and answers group N, the committer stages and writes group N+1;
// at most one written group waits for the responder, so the writes arriving during a sync
// form the next group. Nothing is published or acknowledged before its sync returned.
// A store failure while writing a group discards that group's staged revisions only (the
// earlier groups are written, and published once synced): the served tree stays equal to the
// stored one. A failed sync stops the process (neither publishing nor refusing the revisions
// would be true; a restart serves what the store holds).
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
  // memory store; with a durable store on the responder thread, once for the groups published
  // since its last call, before their writers are answered.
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
  // A caller's answer, made by the committer and delivered by the responder.
  struct Answer {
    Done done;
    absl::StatusOr<std::shared_ptr<const ChangeEvent>> result;
  };
  // A group written to the store (not yet synced), or refused: its answers, how many jobs it
  // stands for, and its newest staged revision (0 if none).
  struct Written {
    std::vector<Answer> answers;
    int64_t jobs = 0;
    int64_t last_revision = 0;
  };
  size_t MaxGroup() const;
  void RunCommitter();
  void RunResponder();
  // Stages a group and writes it to the store without waiting for the sync.
  Written WriteGroup(std::vector<Job>& jobs);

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

  absl::Mutex answers_mu_;
  // Written groups, oldest first, waiting for the responder's sync.
  std::deque<Written> written_ ABSL_GUARDED_BY(answers_mu_);
  bool committer_done_ ABSL_GUARDED_BY(answers_mu_) = false;
  std::thread responder_;
  // Statistics, logged when the write path stops: revisions written in groups_ store
  // transactions (committer thread), and syncs (responder thread, read after both joined).
  int64_t jobs_ = 0, groups_ = 0, largest_group_ = 0;
  int64_t syncs_ = 0;
};

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_WRITE_PATH_H_
