// A mirror: the server's tree (or one subtree of it) held in this process and kept current by
// one WatchTree stream, so that lookups cost what an in-process FrameTree lookup costs instead
// of a round trip. It holds a FrameTree (the engine the server runs) and replays the server's
// revisions into it in order, whole (a reader never sees half a batch); every answer carries the
// revision it was read at and equals, bit for bit, what the server answers at that revision.
//
//   std::unique_ptr<Client> client = *Client::Connect("127.0.0.1:50051");
//   std::unique_ptr<Mirror> mirror = Mirror::Start(*client);
//   mirror->WaitUntilSynced(absl::Now() + absl::Seconds(5));
//   absl::StatusOr<LookupResult> X_WB = mirror->Lookup("world", "base");
//
//   WriteResult w = *client->PutStatic("tool", "base", X_BT);
//   mirror->WaitForRevision(w.revision, absl::Now() + absl::Seconds(1));  // read your write
//
// Reads are lock-free on the read path (a thread re-reads the mirror's current revision only
// when it has changed) and never wait for an update being applied. Thread-safe: any number of
// threads may read; a Mirror must not outlive the Client it was started from.
#ifndef FRAMETREE_CLIENT_MIRROR_H_
#define FRAMETREE_CLIENT_MIRROR_H_

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "client/client.h"
#include "frametree/core/frame_tree.h"

namespace frametree {

struct MirrorOptions {
  // Only this frame's subtree ("" = every frame the client's credential may read). Lookups of
  // frames outside it fail, naming it; memory is in proportion to the subtree.
  std::string root;
  // How many revisions stay readable with at_revision (the server's own window may be longer).
  int32_t retained_revisions = 64;
  // Keep at most this much history per dynamic frame (the newest samples), to save memory; a
  // lookup that needs older samples is OUT_OF_RANGE and says the mirror dropped them. Unset:
  // the server's own limits, every sample (exact).
  std::optional<HistoryLimits> max_history;
  // With a bound > 0: once the mirror has not been confirmed current for longer (no event and
  // no keepalive on a healthy stream), reads fail UNAVAILABLE instead of answering from an old
  // tree. Keep it above `keepalive` plus the network's delay.
  absl::Duration staleness_bound = absl::ZeroDuration();
  // How often the server confirms an idle stream (WatchTreeRequest.keepalive_interval).
  absl::Duration keepalive = absl::Seconds(1);
  // Reconnection after the stream breaks: exponential from initial to max (no attempt limit).
  absl::Duration initial_backoff = absl::Milliseconds(100);
  absl::Duration max_backoff = absl::Seconds(2);
  // Called right after each revision the mirror publishes (the first copy included), with
  // that revision, on the thread that applied it: one of gRPC's callback threads for most
  // revisions, the mirror's own thread for the first copy and big revisions. Calls never
  // overlap. Keep it short and never block in it: the next event waits for it, and so may
  // other calls of this process on gRPC's threads. Never destroy the Mirror from it.
  std::function<void(int64_t revision)> on_revision;
};

struct MirrorStatus {
  enum class State : uint8_t {
    kConnecting = 0,    // no tree yet: waiting for the server or its first snapshot
    kLive = 1,          // following the server's revisions
    kResyncing = 2,     // building a fresh copy aside (answers come from the old one meanwhile)
    kDisconnected = 3,  // the stream broke; reconnecting with backoff, resuming where it was
  };
  State state = State::kConnecting;
  int64_t revision = 0;         // the revision reads answer at (0 before the first sync)
  int64_t server_revision = 0;  // the server's newest revision the mirror has heard of
  int64_t behind = 0;           // server_revision - revision
  // How long the mirror has been behind (since it heard of a revision it has not applied yet);
  // zero when it is not.
  absl::Duration behind_for = absl::ZeroDuration();
  // Since the mirror was last confirmed current (an event or keepalive on a healthy stream).
  absl::Duration age = absl::InfiniteDuration();
  TimeNs commit_time_ns = 0;  // of the newest revision applied
  int32_t frames = 0;
  std::size_t approximate_bytes = 0;  // the tree's heap bytes (Snapshot::ApproximateBytes)
  int64_t resyncs = 0;                // fresh copies taken after the first
  int64_t reconnects = 0;             // streams that broke and were reopened
  std::string incarnation;            // the server's (GetStatsResponse.incarnation)
  absl::Status last_error;            // why the last stream ended (OK if none did)
  // From Start() to the first copy in place (zero before).
  absl::Duration first_sync = absl::ZeroDuration();
  // The largest message the stream has delivered (a snapshot part or an event), bytes.
  int64_t largest_message_bytes = 0;
  // Revisions of the current copy replayed in place (one sample appended to a frame it holds,
  // FrameTree::ReplaySample's fast path) rather than by the general writer.
  int64_t replayed_in_place = 0;
};

const char* MirrorStateName(MirrorStatus::State state);

class Mirror {
 public:
  // Starts following the server `client` talks to (with a thread of its own for the first
  // copy, resyncs and reconnects; small revisions are applied on gRPC's threads). Reads fail
  // UNAVAILABLE until the first copy is complete (WaitUntilSynced).
  static std::unique_ptr<Mirror> Start(Client& client, MirrorOptions options = {});
  // The same over `channel` (e.g. client::MakeChannel's), with a Client of its own made with
  // `client_options` (its token; its retry jitter spreads the reconnections).
  static std::unique_ptr<Mirror> Start(std::shared_ptr<grpc::Channel> channel,
                                       MirrorOptions options = {},
                                       const ClientOptions& client_options = {});
  ~Mirror();  // stops the stream and joins its thread
  Mirror(const Mirror&) = delete;
  Mirror& operator=(const Mirror&) = delete;

  // Until the first copy is in place: OK, or DEADLINE_EXCEEDED with the last stream error.
  absl::Status WaitUntilSynced(absl::Time deadline) const;
  // Until revision() >= revision (e.g. a write's WriteResult::revision): OK, or
  // DEADLINE_EXCEEDED naming both revisions.
  absl::Status WaitForRevision(int64_t revision, absl::Time deadline) const;
  int64_t revision() const;
  MirrorStatus status() const;
  const MirrorOptions& options() const { return options_; }

  // The reads of Client, answered from the copy; at_revision 0 = the mirror's newest, else
  // within its retained window (older: OUT_OF_RANGE; newer than it has: OUT_OF_RANGE).
  absl::StatusOr<LookupResult> Lookup(const std::string& target, const std::string& source,
                                      const LookupTime& time = LookupTime::Latest()) const;
  absl::StatusOr<LookupResult> Lookup(const LookupQuery& query, int64_t at_revision = 0) const;
  absl::StatusOr<LookupBatchResult> LookupBatch(const std::vector<LookupQuery>& queries,
                                                int64_t at_revision = 0) const;
  absl::StatusOr<TransformResult> Compose(const std::vector<ComposeTerm>& terms,
                                          int64_t at_revision = 0) const;
  absl::StatusOr<ApplyResult> Apply(const ComposeTerm& X_AB, const std::vector<Vector3>& points_B,
                                    const std::vector<Vector3>& vectors_B = {},
                                    const std::vector<RigidTransform>& poses_B = {},
                                    int64_t at_revision = 0) const;
  absl::StatusOr<FrameList> ListFrames(const std::string& root = "", int64_t at_revision = 0) const;
  absl::StatusOr<FrameAt> GetFrame(const std::string& name, int64_t at_revision = 0) const;
  // The copy itself, for the core's own API (Snapshot::Lookup without the Client's result
  // conversion, SnapshotReader-style loops): the newest, or the one at `at_revision`.
  absl::StatusOr<std::shared_ptr<const Snapshot>> snapshot(int64_t at_revision = 0) const;

  // What one revision of the copy is (internal; readers hold it through a thread's cache).
  struct View;

 private:
  class Follower;
  Mirror(Client& client, MirrorOptions options);

  // The current view, through this thread's cache: valid until this thread's next read of any
  // mirror. UNAVAILABLE before the first sync and when stale.
  absl::StatusOr<const View*> Current() const;
  // The snapshot a read at `at_revision` uses, and the revision it reports.
  absl::StatusOr<std::pair<std::shared_ptr<const Snapshot>, int64_t>> SnapshotFor(
      const View& view, int64_t at_revision) const;
  absl::StatusOr<LookupResult> LookupIn(const View& view, const Snapshot& snapshot,
                                        int64_t revision, const LookupQuery& query,
                                        const std::string& field) const;
  absl::StatusOr<RigidTransform> TermIn(const View& view, const Snapshot& snapshot,
                                        int64_t revision, const ComposeTerm& term,
                                        const std::string& field) const;
  // The mirror's view in an error: the subtree, the revision, the history it dropped.
  absl::Status Explain(const View& view, const absl::Status& status, int64_t revision) const;
  FrameInfo InfoOf(const View& view, const FrameRecord& record) const;

  // Called by the follower thread.
  void Publish(std::shared_ptr<const View> view);

  const MirrorOptions options_;
  const uint64_t id_;                   // process-wide unique: the key of the threads' caches
  std::unique_ptr<Client> own_client_;  // when started from a channel
  std::unique_ptr<Follower> follower_;

  mutable std::mutex mu_;
  mutable std::condition_variable published_;
  std::shared_ptr<const View> view_;  // guarded by mu_; null before the first sync
  std::atomic<uint64_t> epoch_{0};    // changes with every view published
  std::atomic<int64_t> revision_{0};
  // When the view was last confirmed current (ns since the epoch), for the staleness bound.
  std::atomic<int64_t> fresh_at_ns_{0};

  friend class Follower;
};

}  // namespace frametree

#endif  // FRAMETREE_CLIENT_MIRROR_H_
