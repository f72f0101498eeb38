// The registry of live watch streams (WatchTree, WatchTransform) and the fan-out that wakes
// them after every commit. It knows streams only through the Watcher interface, so it runs,
// and is tested, without gRPC.
#ifndef FRAMETREE_SERVER_WATCH_HUB_H_
#define FRAMETREE_SERVER_WATCH_HUB_H_

#include <cstddef>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "server/fan_out_pool.h"

namespace frametree::server {

// A live watch stream, woken after every commit.
class Watcher {
 public:
  // `connection`: the client's address (ServerContext::peer()), one per HTTP/2 connection.
  explicit Watcher(std::string connection) : connection_(std::move(connection)) {}
  virtual ~Watcher() = default;
  const std::string& connection() const { return connection_; }
  // A new revision may be available (called without the hub's lock, on the notifying thread
  // or on one of the hub's fan-out threads: never blocks).
  virtual void Poke() = 0;
  // Ends the stream with `status` (server shutdown).
  virtual void Stop(const absl::Status& status) = 0;
  // The credentials were reloaded: ends the stream if its caller may no longer watch it.
  virtual void Revalidate() = 0;

 private:
  const std::string connection_;
};

// The registry of live watch streams. Its lock is held only to read or change the registry,
// never while a watcher is poked or stopped: a Poke's StartWrite made on a thread that is not
// gRPC's own (the committer, a fan-out worker, the main thread at shutdown) can run the
// handler of a call that arrived meanwhile on that connection before it returns (gRPC 1.51
// runs such "inlineable" completions at the end of the batch), and that handler may register
// a watch (Add) or read the count (GetStats). Lock order: hub, then a watcher's own lock; a
// watcher never calls into the hub while holding its own lock.
class WatchHub {
 public:
  WatchHub(int max_watchers, int fanout_threads);

  // Registers `watcher`; UNAVAILABLE once shutting down, RESOURCE_EXHAUSTED past the limit.
  absl::Status Add(Watcher* watcher);
  // Unregisters `watcher`, then waits until no walk that may still reach it is running, so
  // the caller may delete it. Never called from a walk's own thread (gRPC runs a reactor's
  // OnDone on its executor for reactors that are not inlineable, as ours are not).
  void Remove(Watcher* watcher);
  // Pokes every watcher, without the hub's lock. One caller at a time walks: a call made
  // meanwhile (another commit) only asks the running walk to go round once more (a Poke
  // reads the newest revision), so no caller ever waits for another's fan-out. The streams of
  // different connections are poked from up to fanout_threads threads at once (each
  // connection's streams from one thread, one after another).
  void NotifyAll();
  // Refuses new watches and stops every registered one with UNAVAILABLE.
  void ShutdownAll();
  // Revalidates every watcher (a walk like ShutdownAll's: without the hub's lock).
  void RevalidateAll();
  int count();

 private:
  // Splits the watchers, in connection order, into at most pool_.threads() runs of whole
  // connections of about equal size. Called by the walking NotifyAll only.
  void Partition() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  absl::Mutex mu_;
  // Ordered by connection, so that a commit writes to the streams of one connection one after
  // another: while gRPC is still busy with one connection's write, the next writes to it
  // queue behind it and leave in the same flush.
  struct ByConnection {
    bool operator()(const Watcher* a, const Watcher* b) const {
      if (a->connection() != b->connection()) return a->connection() < b->connection();
      return a < b;
    }
  };
  std::set<Watcher*, ByConnection> watchers_ ABSL_GUARDED_BY(mu_);
  // watchers_ as a vector, cut into parts_ ([begin, end) of ordered_), one per thread.
  // Written (by Partition, under mu_) and read only by the walking NotifyAll (notifying_).
  std::vector<Watcher*> ordered_;
  std::vector<std::pair<size_t, size_t>> parts_;
  bool parts_dirty_ ABSL_GUARDED_BY(mu_) = true;
  bool shutting_down_ ABSL_GUARDED_BY(mu_) = false;
  // Walks over a copy of the watchers running without mu_ (NotifyAll, ShutdownAll): a removed
  // watcher is not deleted before they end.
  int walkers_ ABSL_GUARDED_BY(mu_) = 0;
  int removers_waiting_ ABSL_GUARDED_BY(mu_) = 0;  // Remove calls waiting for walkers_ == 0
  bool notifying_ ABSL_GUARDED_BY(mu_) = false;    // a NotifyAll is walking
  bool again_ ABSL_GUARDED_BY(mu_) = false;        // and was asked meanwhile to walk once more
  const int max_watchers_;
  FanOutPool pool_;  // used by the one NotifyAll that walks
};

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_WATCH_HUB_H_
