// The queue of writes waiting to be committed, and who commits them: at most one thread at a
// time, so that groups commit in submit order. That is either a submitting thread (the
// leader: a Push that finds no one committing and few frame operations queued) or the owner's
// committer thread, which takes over bigger queues and every job pushed without may_lead.
// The server's write path (group commit) and the replicated store (one job at a time) both
// queue through it.
#ifndef FRAMETREE_STORE_WRITE_QUEUE_H_
#define FRAMETREE_STORE_WRITE_QUEUE_H_

#include <cstddef>
#include <cstdint>
#include <deque>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "store/write_job.h"

namespace frametree::store {

class WriteQueue {
 public:
  struct Options {
    size_t max_group = 1;  // most jobs one Take moves out
    // A Push may lead only while at most this many frame operations are queued (an expiry
    // counts one); a leader hands a bigger queue to the committer.
    int64_t max_leader_ops = 0;
    // An expiry pushed while another waits is dropped (it would find what the first expires).
    bool coalesce_expiries = false;
  };
  enum class Pushed {
    kQueued,   // the committer, or the thread committing now, takes it
    kLead,     // the caller commits now: TakeToLead until it returns false
    kRefused,  // stopped (the job was answered UNAVAILABLE), or a coalesced expiry
  };

  explicit WriteQueue(Options options) : options_(options) {}

  Pushed Push(WriteJob job, bool may_lead);
  // The leader's next group; false (no longer leading) once the queue is empty or holds more
  // than max_leader_ops (then handed to the committer).
  bool TakeToLead(std::vector<WriteJob>* group);
  // The committer's next group: blocks until it is handed jobs; false once stopped with every
  // job taken.
  bool TakeToCommit(std::vector<WriteJob>* group);
  // `jobs` taken jobs were answered.
  void Answered(int64_t jobs);
  // Blocks until every job pushed before the call is answered, or `timeout` passed.
  void Flush(absl::Duration timeout);
  // Refuses further pushes; TakeToCommit still hands out what is queued, then returns false.
  // A leader still leading keeps the committer waiting until it is done.
  void Stop();

 private:
  enum class Active { kNone, kLeader, kCommitter };
  void TakeGroup(std::vector<WriteJob>* group) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const Options options_;
  absl::Mutex mu_;
  std::deque<WriteJob> queue_ ABSL_GUARDED_BY(mu_);
  int64_t submitted_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t answered_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t queued_ops_ ABSL_GUARDED_BY(mu_) = 0;
  bool expiry_queued_ ABSL_GUARDED_BY(mu_) = false;
  bool stopped_ ABSL_GUARDED_BY(mu_) = false;
  Active active_ ABSL_GUARDED_BY(mu_) = Active::kNone;
};

}  // namespace frametree::store

#endif  // FRAMETREE_STORE_WRITE_QUEUE_H_
