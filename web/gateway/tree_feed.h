// The gateway's feed of the tree: a thread that follows a Mirror's revisions and turns each
// into a Delta, the edges (X_PC) that changed in it and the frames that left, for the Foxglove
// channel and the page's event stream. Frames are compared with what the feed last sent, not
// with the revision before, so that a resync (a restarted memory server, another
// incarnation) sends exactly what differs from what the listeners hold.
#ifndef FRAMETREE_WEB_GATEWAY_TREE_FEED_H_
#define FRAMETREE_WEB_GATEWAY_TREE_FEED_H_

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "client/mirror.h"
#include "frametree/core/rigid_transform.h"

namespace frametree::web {

// One edge as the feed last sent it: X_PC at `stamp_ns` (a dynamic frame's newest sample, a
// static frame's time of its last write).
struct Edge {
  std::string parent;
  TimeNs stamp_ns = 0;
  RigidTransform X_PC = RigidTransform::Identity();
};

struct Delta {
  int64_t revision = 0;
  TimeNs commit_time_ns = 0;
  // Edges that appeared or changed (child name, edge); roots have no edge.
  std::vector<std::pair<std::string, Edge>> changed;
  // Frames that were deleted or became roots.
  std::vector<std::string> removed;
};

class TreeFeed {
 public:
  using Sink = std::function<void(std::shared_ptr<const Delta>)>;
  // Sinks are called on the feed's thread, in revision order, one Delta per revision the
  // mirror published (revisions the mirror no longer retains when the feed gets to them are
  // folded into the next one).
  TreeFeed(const Mirror& mirror, std::vector<Sink> sinks);
  ~TreeFeed();
  TreeFeed(const TreeFeed&) = delete;
  TreeFeed& operator=(const TreeFeed&) = delete;

  // Called from MirrorOptions::on_revision: wakes the thread (never blocks for long).
  void Notify(int64_t revision);
  int64_t revision() const;

 private:
  void Run();
  // The delta from what was sent to `snapshot`; updates sent_.
  std::shared_ptr<Delta> Diff(const Snapshot& snapshot, bool by_value);

  const Mirror& mirror_;
  const std::vector<Sink> sinks_;
  mutable std::mutex mu_;
  std::condition_variable wake_;
  int64_t notified_ = 0;  // guarded by mu_
  bool stop_ = false;     // guarded by mu_
  // What the listeners hold (the feed's thread only).
  std::unordered_map<std::string, Edge> sent_;
  std::unordered_map<std::string, int64_t> sent_revision_;  // frame -> its modified_revision
  int64_t revision_ = 0;                                    // guarded by mu_
  std::string incarnation_;
  int64_t resyncs_ = 0;
  std::thread thread_;
};

}  // namespace frametree::web

#endif  // FRAMETREE_WEB_GATEWAY_TREE_FEED_H_
