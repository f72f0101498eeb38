// Reads that wait for a revision without holding a thread. A replica (etcd store) may be asked
// for a revision another replica committed that is still on its way here; the read then waits,
// bounded, until this replica has applied it. Blocking a gRPC callback thread for that long
// would stall every other call the server answers, so the read is parked here instead and run
// by this object's own thread when the revision arrives (Notify() wakes it) or when its deadline
// passes, whichever comes first, exactly once.
#ifndef FRAMETREE_SERVER_REVISION_WAITERS_H_
#define FRAMETREE_SERVER_REVISION_WAITERS_H_

#include <cstdint>
#include <functional>
#include <map>
#include <thread>
#include <vector>

#include "absl/functional/any_invocable.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"

namespace frametree::server {

class RevisionWaiters {
 public:
  using Run = absl::AnyInvocable<void() &&>;
  // `revision` gives the newest applied revision (any thread).
  explicit RevisionWaiters(std::function<int64_t()> revision);
  // Runs what is still parked (as Shutdown does), then stops the timer thread.
  ~RevisionWaiters();
  RevisionWaiters(const RevisionWaiters&) = delete;
  RevisionWaiters& operator=(const RevisionWaiters&) = delete;

  // Runs `run` once revision() >= `revision` or at `deadline`; at once (on the caller's thread)
  // if either holds already or after Shutdown().
  void RunAt(int64_t revision, absl::Time deadline, Run run);
  // After each applied revision: wakes the thread that runs the parked reads it satisfies
  // (never runs them on the caller's thread).
  void Notify();
  // Runs every parked read now (a server going down answers them rather than wait), and runs
  // later ones at once.
  void Shutdown();
  int parked() const;

 private:
  struct Parked {
    absl::Time deadline;
    Run run;
  };
  void TimerLoop();
  // Requires mu_: moves the reads that are due (revision reached or deadline passed, or all of
  // them) into `due`.
  void TakeDueLocked(int64_t revision, absl::Time now, bool all, std::vector<Run>* due)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const std::function<int64_t()> revision_;
  mutable absl::Mutex mu_;
  // Keyed by the revision waited for; the timer scans them for deadlines (there are few).
  std::multimap<int64_t, Parked> parked_ ABSL_GUARDED_BY(mu_);
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  int64_t changes_ ABSL_GUARDED_BY(mu_) = 0;  // wakes the timer when a read is parked
  std::thread timer_;
};

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_REVISION_WAITERS_H_
