// The events of a mirror stream (WatchTreeRequest.mirror): a change feed that a copy of the
// view replays to hold, at every revision, exactly the server's frames and sample histories.
// Frames are sent whole (FrameChange.full: settings and the stored history) when a copy cannot
// derive them from what it holds, and as the samples written otherwise (FrameChange.written).
#ifndef FRAMETREE_SERVER_MIRROR_FEED_H_
#define FRAMETREE_SERVER_MIRROR_FEED_H_

#include <cstddef>
#include <map>
#include <memory>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "frametree/core/frame_tree.h"
#include "frametree/v1/frametree.pb.h"
#include "server/auth.h"

namespace frametree::server {

// Is `name` in the subtree of `root` in `snapshot` (itself included)?
bool InSubtree(const Snapshot& snapshot, absl::string_view name, absl::string_view root);

// What one stream shows: the frames of a subtree ("" = all) its caller may read.
struct StreamView {
  std::string root;
  Caller caller;

  bool Shows(const Snapshot& snapshot, absl::string_view name) const {
    return caller.MayRead(name) && (root.empty() || InSubtree(snapshot, name, root));
  }
  // Whether a shown frame's parent is outside the view (a copy holds it as a root).
  bool IsViewRoot(const FrameRecord& frame) const {
    return !frame.parent.empty() && (frame.name == root || !caller.MayRead(frame.parent));
  }
};

// Appends `frame` (its history from sample `from` on) to `out` as a full change of `kind`,
// within `budget` bytes of changes: as many samples as fit, with history_continues when some
// are left. Returns the index of the first sample not sent (frame.samples.size() when all were;
// `from`, with nothing appended, when not even the frame's fields fit, unless `out` holds no
// change yet: then at least one sample goes, so that every part makes progress).
size_t AppendFullChange(const FrameRecord& frame, size_t from, v1::FrameChange::Kind kind,
                        const StreamView& view, size_t budget, v1::WatchTreeEvent* out);

// One frame of a snapshot part: appends what fits of `frame` from sample `*next_sample` on to
// `out`, whose changes take `*bytes` (both updated), within `max_bytes`. True when the frame is
// in whole (then *next_sample is 0 again); false when the part is full: the next part starts
// with this frame, at *next_sample.
bool AppendSnapshotFrame(const FrameRecord& frame, const StreamView& view, size_t max_bytes,
                         size_t* next_sample, size_t* bytes, v1::WatchTreeEvent* out);

// The mirror event of `event` for `view`: `after` is the snapshot at its revision, `before` the
// one before it (nullptr if no longer retained). False when the event needs `before` (a frame
// in a subtree view went, or changed in place) and it is missing: the stream has fallen behind.
bool MirrorEvent(const ChangeEvent& event, const Snapshot* before, const Snapshot& after,
                 const StreamView& view, v1::WatchTreeEvent* out);

// The mirror events of the newest revision, made once for every stream of the same subtree
// whose caller is not limited by credentials (a hundred mirrors of one tree convert each
// revision once, not a hundred times). Streams of authenticated callers convert their own: a
// credentials reload must change what they see at once.
class SharedMirrorEvents {
 public:
  // The event of `event.revision` for (root, an unauthenticated caller), made by the first
  // stream that asks; nullptr when MirrorEvent fails (the stream fell behind).
  std::shared_ptr<const v1::WatchTreeEvent> Get(const FrameTree& tree, const ChangeEvent& event,
                                                const std::string& root);

 private:
  absl::Mutex mu_;
  int64_t revision_ ABSL_GUARDED_BY(mu_) = -1;
  std::map<std::string, std::shared_ptr<const v1::WatchTreeEvent>> by_root_ ABSL_GUARDED_BY(mu_);
};

// The mirror event of `event` for `view`, from the tree's retained snapshots (nullptr when they
// are no longer there, or MirrorEvent fails).
std::shared_ptr<const v1::WatchTreeEvent> MakeMirrorEvent(const FrameTree& tree,
                                                          const ChangeEvent& event,
                                                          const StreamView& view);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_MIRROR_FEED_H_
