// The parts of a Mirror its two files share (not installed): one published revision of the
// copy (Mirror::View) and the follower thread that keeps the copy current.
#ifndef FRAMETREE_CLIENT_MIRROR_VIEW_H_
#define FRAMETREE_CLIENT_MIRROR_VIEW_H_

#include <grpcpp/grpcpp.h>

#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "client/mirror.h"
#include "frametree/core/frame_tree.h"
#include "frametree/v1/frametree.pb.h"

namespace frametree {

// The frames whose parent is outside the view (held as roots of the copy): their parent and
// depth in the server's tree, as of their last change.
using ViewRoots = absl::flat_hash_map<std::string, std::pair<std::string, int32_t>>;

// A stream the copy cannot follow (INTERNAL; the follower then takes a fresh copy).
inline absl::Status ProtocolError(absl::string_view what) {
  return absl::InternalError(absl::StrCat("mirror stream: ", what));
}

struct Mirror::View {
  uint64_t epoch = 0;
  std::shared_ptr<FrameTree> tree;
  std::shared_ptr<const Snapshot> snapshot;  // the tree's newest
  // The revision reads answer at: >= snapshot->revision(); the revisions in between changed
  // nothing in the view (progress events).
  int64_t revision = 0;
  std::shared_ptr<const ViewRoots> view_roots;
};

// Follows the server on its own thread: one WatchTree stream in mirror mode at a time; the first
// (and every resync) builds a tree aside from the snapshot and publishes it whole, every later
// event is replayed into that tree as one revision.
class Mirror::Follower {
 public:
  Follower(Mirror* mirror, Client& client);
  ~Follower();  // Stop()
  // Stops the stream and joins the thread (the Mirror calls it before it goes).
  void Stop();
  // Fills the status fields the follower owns.
  void Fill(MirrorStatus* status) const;
  absl::Status last_error() const;

 private:
  void Run();
  class Stream;
  // Where a stream stands, for HandleEvent.
  struct StreamState {
    grpc::ClientContext* context;
    bool fresh;            // it started from a snapshot
    bool synced;           // its copy is complete (a resumed stream's from the start)
    bool checked = false;  // the server's incarnation was checked
  };
  // One stream, until it ends; `fresh`: from a snapshot. Returns why it ended.
  absl::Status RunStream(bool fresh);
  // One event of a stream, in order (never two at once). An error breaks the stream off.
  absl::Status HandleEvent(const v1::WatchTreeEvent& event, StreamState* state);
  // On a stream's first event (or its end, when it had none): OK when the server's incarnation
  // (its initial metadata) is the one the copy follows, or the stream starts a fresh copy;
  // ABORTED otherwise.
  absl::Status CheckIncarnation(const grpc::ClientContext& context, bool fresh);
  // Adds a snapshot part's frames to building_.
  absl::Status AddSnapshotPart(const v1::WatchTreeEvent& event);
  // The tree of building_ at the snapshot's revision, published whole.
  absl::Status SwapIn(const v1::WatchTreeEvent& event);
  // One revision replayed into tree_.
  absl::Status ApplyEvent(const v1::WatchTreeEvent& event);
  // ApplyEvent's hot path: a revision that wrote one sample of a dynamic frame the copy holds,
  // replayed through a prepared sample (FrameTree::ReplaySample). False when the event is not
  // one (ApplyEvent's general path then applies it).
  absl::StatusOr<bool> ApplyOneSample(const v1::WatchTreeEvent& event);
  // INTERNAL when `frame`'s history in `after` is not what the server says it is.
  absl::Status CheckHistory(const Snapshot& after, const v1::Frame& frame, int64_t revision) const;
  absl::StatusOr<FrameRecord> RecordOf(const v1::FrameChange& change) const;
  // A dynamic frame's TTL and history limits in the copy (the server's, capped by max_history).
  struct FrameLimits {
    std::optional<TimeNs> ttl_ns;
    HistoryLimits history;
    bool operator==(const FrameLimits& o) const {
      return ttl_ns == o.ttl_ns && history.window_ns == o.history.window_ns &&
             history.max_samples == o.history.max_samples;
    }
  };
  absl::StatusOr<FrameLimits> LimitsOf(const v1::Frame& frame) const;
  // Whether the error that ended a resumed stream means the copy must start afresh.
  bool NeedsFreshCopy(const absl::Status& status) const;
  void PublishView(TimeNs commit_time_ns);
  void MarkFresh();
  bool Sleep(absl::Duration d);  // false once stopping
  void SetState(MirrorStatus::State state);

  Mirror* const mirror_;
  Client& client_;

  mutable std::mutex mu_;
  std::condition_variable wake_;
  bool stopping_ = false;                   // mu_
  grpc::ClientContext* context_ = nullptr;  // mu_: the open stream's, to cancel it
  MirrorStatus::State state_ = MirrorStatus::State::kConnecting;  // mu_
  int64_t server_revision_ = 0;                                   // mu_
  TimeNs commit_time_ns_ = 0;                                     // mu_
  int64_t resyncs_ = 0;                                           // mu_
  int64_t reconnects_ = 0;                                        // mu_
  std::string incarnation_;                                       // mu_ (written by the thread)
  const absl::Time started_ = absl::Now();
  absl::Duration first_sync_ = absl::ZeroDuration();  // mu_
  int64_t largest_message_bytes_ = 0;                 // mu_
  // Since when server_revision_ has been ahead of what was applied (InfinitePast: it is not).
  absl::Time behind_since_ = absl::InfinitePast();  // mu_
  int64_t applied_published_ = 0;                   // mu_: the revision last published
  absl::Status last_error_;                         // mu_

  // The follower thread's own.
  std::shared_ptr<FrameTree> tree_;
  int64_t applied_ = 0;
  std::string applied_incarnation_;  // the incarnation applied_ counts in
  bool resync_ = false;
  ViewRoots roots_;
  std::shared_ptr<const ViewRoots> published_roots_;
  // ApplyOneSample's, by frame name, with the frame's parent in the copy and the authority
  // last written with (cleared whenever the general path runs, and when too many).
  static constexpr size_t kMaxPreparedSamples = 4096;
  struct Prepared {
    PreparedSample sample;
    FrameLimits limits;  // the frame's in the copy
  };
  absl::flat_hash_map<std::string, Prepared> prepared_;
  std::vector<FrameRecord> building_;
  bool building_continues_ = false;  // building_.back()'s history goes on in the next change
  std::thread thread_;
};

}  // namespace frametree

#endif  // FRAMETREE_CLIENT_MIRROR_VIEW_H_
