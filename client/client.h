// frametree::Client: the C++ client of a frametree server. One typed method per RPC, returning
// absl::StatusOr of the core math types (RigidTransform, Vector3, ...) or of small result
// structs; a default and a per-call deadline; retries with exponential backoff for UNAVAILABLE
// on reads only; and watches that reconnect and resume where they stopped.
//
//   absl::StatusOr<std::unique_ptr<frametree::Client>> client =
//       frametree::Client::Connect("127.0.0.1:50051");
//   absl::StatusOr<frametree::LookupResult> X_world_camera =
//       (*client)->Lookup("world", "camera");          // p_world = X_world_camera * p_camera
//
// Errors: the server's gRPC status becomes an absl::Status with the same code and message; the
// server's machine-readable frametree.v1.ErrorDetail rides along as a payload (GetErrorDetail).
// A Client is thread-safe: calls and watches may run from any number of threads at once.
#ifndef FRAMETREE_CLIENT_CLIENT_H_
#define FRAMETREE_CLIENT_CLIENT_H_

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "client/channel.h"
#include "frametree/core/frame_tree_types.h"
#include "frametree/core/rigid_transform.h"
#include "frametree/core/vector3.h"
#include "frametree/v1/frametree.grpc.pb.h"
#include "wire/error_detail.h"
#include "wire/grpc_status.h"
#include "wire/lookup.h"
#include "wire/time.h"
#include "wire/transform.h"
#include "wire/write_batch.h"

namespace frametree {

// ------------------------------------------------------------------------------------- errors

// The type URL of the ErrorDetail payload on the absl::Status values the client returns.
inline constexpr absl::string_view kErrorDetailPayloadUrl = wire::kErrorDetailTypeUrl;

// The server's ErrorDetail of an error returned by a Client method (frame, edge, field, time
// range, revision), or nullopt when the status carries none (e.g. a connection failure).
std::optional<v1::ErrorDetail> GetErrorDetail(const absl::Status& status);

// grpc::Status -> absl::Status: same code and message, the ErrorDetail found in the
// google.rpc.Status details (grpc::Status::error_details()) attached as a payload.
using wire::FromGrpcStatus;

// The canonical upper-case name of a status code ("NOT_FOUND").
const char* StatusCodeName(absl::StatusCode code);

// ------------------------------------------------------------------------------------- options

// Retries of reads that failed with UNAVAILABLE (the server is down, restarting or not reached
// yet). Writes are never retried: a write whose answer was lost may have been applied.
struct RetryPolicy {
  // Attempts in all, the first included (1 = no retry). Retries also stop at the deadline.
  int max_attempts = 5;
  // Wait before the first retry; each next wait is `multiplier` times longer, capped at
  // `max_backoff`, with ±`jitter` (a fraction) of random spread.
  absl::Duration initial_backoff = absl::Milliseconds(100);
  absl::Duration max_backoff = absl::Seconds(2);
  double multiplier = 2.0;
  double jitter = 0.2;

  static RetryPolicy None() { return Backoff(1, absl::Milliseconds(100), absl::Seconds(2)); }
  static RetryPolicy Backoff(int max_attempts, absl::Duration initial, absl::Duration max) {
    RetryPolicy p;
    p.max_attempts = max_attempts;
    p.initial_backoff = initial;
    p.max_backoff = max;
    return p;
  }
};

struct ClientOptions {
  // Keepalive and message size (see client/channel.h). The channel's own reconnect backoff is
  // set from `retry` so that a retry finds a freshly attempted connection.
  client::ChannelOptions channel;
  // The deadline of a call made without CallOptions::timeout / deadline.
  absl::Duration default_timeout = absl::Seconds(10);
  RetryPolicy retry;
  // Recorded as the authority of writes (tf2's authority), unless a write names its own.
  // (A server with an auth file records the credential's name instead.)
  std::string authority;
  // A bearer token, sent as `authorization: Bearer <token>` with every call ("" = none).
  std::string token;
};

// Per-call settings. At most one of timeout and deadline; neither: the client's default. The
// deadline covers every retry of the call. Watches: an unset deadline means "forever".
struct CallOptions {
  std::optional<absl::Duration> timeout;
  std::optional<absl::Time> deadline;

  static CallOptions Timeout(absl::Duration d) { return CallOptions{d, std::nullopt}; }
  static CallOptions Deadline(absl::Time t) { return CallOptions{std::nullopt, t}; }
};

// ------------------------------------------------------------------------------------- results

// A frame as the server stores it (v1.Frame with core types).
struct FrameInfo {
  std::string name;
  std::string parent;  // "" for a root
  FrameKind kind = FrameKind::kStatic;
  // X_PC (p_parent = X_PC * p_frame): static: the pose; dynamic: the newest sample's.
  RigidTransform X_PC = RigidTransform::Identity();
  // Dynamic frames only.
  std::optional<TimeNs> newest_stamp_ns;
  std::optional<TimeNs> oldest_stamp_ns;
  int64_t sample_count = 0;
  std::optional<TimeNs> ttl_ns;
  std::optional<HistoryLimits> history;
  std::string authority;
  int64_t modified_revision = 0;
  int32_t depth = 0;
  int32_t child_count = 0;
};

struct WriteResult {
  int64_t revision = 0;
  TimeNs commit_time_ns = 0;
};

struct DeleteResult {
  int64_t revision = 0;
  std::vector<std::string> deleted;
};

struct FrameList {
  int64_t revision = 0;
  std::vector<FrameInfo> frames;  // parents before children
};

struct FrameAt {
  int64_t revision = 0;
  FrameInfo frame;
};

// A lookup of X_TS: target T, source S.
struct LookupQuery {
  std::string target;
  std::string source;
  LookupTime time = LookupTime::Latest();
  Interpolation interpolation = Interpolation::kScLerp;
  bool include_path = false;
  // Time travel (tf2's advanced lookup): T at `time` (must be kAt), S at `source_time_ns`,
  // through `fixed_frame`, assumed not to move. Empty fixed_frame: an ordinary lookup.
  std::string fixed_frame;
  TimeNs source_time_ns = 0;

  // X_target_source at `time`.
  static LookupQuery Of(std::string target, std::string source,
                        LookupTime time = LookupTime::Latest()) {
    LookupQuery q;
    q.target = std::move(target);
    q.source = std::move(source);
    q.time = time;
    return q;
  }
};

struct LookupBatchResult {
  int64_t revision = 0;
  // results[i] answers queries[i]; a failed lookup holds its own error (with ErrorDetail).
  std::vector<absl::StatusOr<LookupResult>> results;
};

// One factor of a Compose product: an inline transform or a lookup, optionally inverted.
struct ComposeTerm {
  std::variant<LookupQuery, RigidTransform> term;
  bool invert = false;
};

struct TransformResult {
  RigidTransform X = RigidTransform::Identity();
  int64_t revision = 0;
};

struct ApplyResult {
  RigidTransform X_AB = RigidTransform::Identity();  // the transform applied
  std::vector<Vector3> points_A;                     // X_AB * p_B
  std::vector<Vector3> vectors_A;                    // R_AB * v_B
  std::vector<RigidTransform> poses_A;               // X_AB * X_BC = X_AC
  int64_t revision = 0;
};

struct MethodStats {
  std::string method;
  int64_t calls = 0;
  int64_t errors = 0;
};

struct ServerStats {
  int64_t revision = 0;
  int64_t frames = 0;
  int64_t samples = 0;
  int64_t oldest_retained_revision = 0;
  int64_t retained_revisions = 0;
  int64_t watchers = 0;
  std::vector<MethodStats> methods;
  TimeNs start_time_ns = 0;
};

// ------------------------------------------------------------------------------------- watches

enum class TreeChangeKind : uint8_t {
  kUnspecified = 0,
  kCreated = 1,
  kUpdated = 2,
  kReparented = 3,
  kDeleted = 4,
  kExpired = 5,
  kRetyped = 6,
};

struct TreeChange {
  TreeChangeKind kind = TreeChangeKind::kUnspecified;
  FrameInfo frame;  // after the change (deletions: its name and last parent)
  std::vector<Sample> samples;
};

// One committed revision, or (snapshot = true) the whole tree at `revision`, every frame as
// kCreated, parents first: the first event of a watch started at 0, or after a resync (see
// WatchOptions). The server sends a big snapshot in parts; the watch delivers them as one.
struct TreeEvent {
  int64_t revision = 0;
  TimeNs commit_time_ns = 0;
  std::string authority;
  bool snapshot = false;
  std::vector<TreeChange> changes;
};

// X_TS's value at `revision`, or the lookup's error at that revision (e.g. a frame deleted).
struct TransformEvent {
  int64_t revision = 0;
  absl::StatusOr<LookupResult> value;
};

struct WatchOptions {
  // Until when the whole watch may run, reconnections included (unset: until cancelled).
  CallOptions call;
  // Reconnection after UNAVAILABLE, or CANCELLED by the server (restart, network): backoff as in
  // RetryPolicy; max_attempts counts consecutive failed reconnects (0 = no limit). A successful
  // reconnect resets the count.
  RetryPolicy reconnect = RetryPolicy::Backoff(0, absl::Milliseconds(100), absl::Seconds(2));
  // What to do when the server can no longer resume from the last revision seen (OUT_OF_RANGE:
  // it was compacted, or the server lost its history): false (default) ends the watch with that
  // error; true starts afresh with a snapshot event (TreeEvent::snapshot), after which the
  // caller must rebuild its view. WatchTree only.
  bool resync_with_snapshot = false;
  // Called (on the watch's thread) each time the stream broke and a reconnection is scheduled.
  std::function<void(const absl::Status&)> on_disconnect;
};

struct WatchTreeOptions {
  std::string root;  // only this subtree; "" = all
  // Deliver every revision > this (0: a snapshot event first).
  int64_t start_after_revision = 0;
  WatchOptions watch;
};

struct WatchTransformOptions {
  LookupTime::Mode mode = LookupTime::Mode::kLatest;  // kAt is not allowed
  Interpolation interpolation = Interpolation::kScLerp;
  absl::Duration min_interval = absl::ZeroDuration();
  double deadband_angle_rad = 0;
  double deadband_distance_m = 0;
  WatchOptions watch;
};

// A running watch: events are delivered in order, on one thread owned by the Watch, to the
// callback given at the start. Return false from the callback to stop. The destructor cancels
// and joins. A Watch must not outlive the Client that started it.
class Watch {
 public:
  ~Watch();
  Watch(const Watch&) = delete;
  Watch& operator=(const Watch&) = delete;

  // Ends the watch (the callback is not called again once Wait() returns).
  void Cancel();
  // Blocks until the watch ends; returns why: OK when the callback stopped it, CANCELLED after
  // Cancel(), else the error that ended it (DEADLINE_EXCEEDED, OUT_OF_RANGE, ...).
  absl::Status Wait();
  // The last revision delivered (0 if none yet).
  int64_t last_revision() const;

 private:
  friend class Client;
  Watch() = default;
  struct State;
  std::shared_ptr<State> state_;
};

// ------------------------------------------------------------------------------------- client

class Client {
 public:
  // The page size ListFrames asks for (the server's largest).
  static constexpr int kListPageSize = 10'000;

  // Creates a client of the server at "host:port" or "unix:/path". Connecting is lazy: this
  // fails only for an empty address; the first call reports an unreachable server.
  static absl::StatusOr<std::unique_ptr<Client>> Connect(const std::string& address,
                                                         const ClientOptions& options = {});
  // A client over an existing channel (e.g. a server's in-process channel, in tests).
  static std::unique_ptr<Client> FromChannel(std::shared_ptr<grpc::Channel> channel,
                                             const ClientOptions& options = {});

  // --- writes (never retried)
  // One atomic batch (core types: PutFrame, MoveFrame, DeleteFrame), one new revision. An empty
  // batch.authority takes ClientOptions::authority.
  absl::StatusOr<WriteResult> PutFrames(const WriteBatch& batch, const CallOptions& call = {});
  // Static frame `name` under `parent` with pose X_parent_name; a root when parent is "".
  absl::StatusOr<WriteResult> PutStatic(const std::string& name, const std::string& parent,
                                        const RigidTransform& X_PC, const CallOptions& call = {});
  // One sample of dynamic frame `name` (unset stamp: the server's commit time).
  absl::StatusOr<WriteResult> PutSample(const std::string& name, const std::string& parent,
                                        const RigidTransform& X_PC,
                                        std::optional<TimeNs> stamp_ns = std::nullopt,
                                        const CallOptions& call = {});
  absl::StatusOr<DeleteResult> DeleteFrames(const std::vector<std::string>& names,
                                            bool recursive = false,
                                            std::optional<int64_t> expected_revision = {},
                                            const CallOptions& call = {});

  // --- reads (retried on UNAVAILABLE, and on CANCELLED: the server drops calls that arrive
  // while it shuts down); at_revision 0 = the newest
  // ListFrames reads every page of the listing (kListPageSize frames a call, each page with
  // the call's timeout; a deadline covers them all): all the frames, of one revision.
  absl::StatusOr<FrameList> ListFrames(const std::string& root = "", int64_t at_revision = 0,
                                       const CallOptions& call = {});
  absl::StatusOr<FrameAt> GetFrame(const std::string& name, int64_t at_revision = 0,
                                   const CallOptions& call = {});
  // X_TS, as tf2's lookupTransform(target, source).
  absl::StatusOr<LookupResult> Lookup(const std::string& target, const std::string& source,
                                      const LookupTime& time = LookupTime::Latest(),
                                      const CallOptions& call = {});
  absl::StatusOr<LookupResult> Lookup(const LookupQuery& query, int64_t at_revision = 0,
                                      const CallOptions& call = {});
  absl::StatusOr<LookupBatchResult> LookupBatch(const std::vector<LookupQuery>& queries,
                                                int64_t at_revision = 0,
                                                const CallOptions& call = {});
  // terms[0] * terms[1] * ...
  absl::StatusOr<TransformResult> Compose(const std::vector<ComposeTerm>& terms,
                                          int64_t at_revision = 0, const CallOptions& call = {});
  // X_AB (the term) applied to points, vectors and poses given in B.
  absl::StatusOr<ApplyResult> Apply(const ComposeTerm& X_AB, const std::vector<Vector3>& points_B,
                                    const std::vector<Vector3>& vectors_B = {},
                                    const std::vector<RigidTransform>& poses_B = {},
                                    int64_t at_revision = 0, const CallOptions& call = {});
  absl::StatusOr<ServerStats> GetStats(const CallOptions& call = {});
  // grpc.health.v1 Check: the serving status name ("SERVING", "NOT_SERVING", ...).
  absl::StatusOr<std::string> Health(const std::string& service = "", const CallOptions& call = {});

  // --- watches: a thread per watch; reconnects on UNAVAILABLE and resumes with no gap and no
  // duplicate (WatchTree: from the last revision delivered; WatchTransform: the value at the
  // newest revision, values at revisions already delivered are dropped).
  std::unique_ptr<Watch> WatchTree(const WatchTreeOptions& options,
                                   std::function<bool(const TreeEvent&)> on_event);
  std::unique_ptr<Watch> WatchTransform(const std::string& target, const std::string& source,
                                        const WatchTransformOptions& options,
                                        std::function<bool(const TransformEvent&)> on_event);

  // The generated stub, for what the typed methods do not cover.
  v1::FrameTree::Stub& stub() { return *stub_; }
  const ClientOptions& options() const { return options_; }

 private:
  Client(std::shared_ptr<grpc::Channel> channel, const ClientOptions& options);

  absl::Time DeadlineOf(const CallOptions& call) const;
  // Runs `attempt` (one RPC with a fresh context at `deadline`), retrying UNAVAILABLE and
  // CANCELLED when `retry` is set.
  absl::Status Call(const CallOptions& call, bool retry,
                    const std::function<grpc::Status(grpc::ClientContext&)>& attempt);

  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::FrameTree::Stub> stub_;
  ClientOptions options_;
};

// ------------------------------------------------------------------------------------- wire
// Conversions between core types and the wire types: those of core types from the wire library
// (wire/), those of the client's own types (LookupQuery, ComposeTerm, FrameInfo) here.
namespace client {

// ToProto(RigidTransform, TransformInput*), ToProto(WriteBatch, PutFramesRequest*),
// FromProto(Transform), FromProto(TransformInput), FromProto(LookupResponse), ...
using wire::FromProto;
using wire::FromTimestamp;
using wire::ToProto;
using wire::ToTimestamp;

void ToProto(const LookupQuery& query, v1::LookupRequest* out);
absl::Status ToProto(const ComposeTerm& term, v1::ComposeTerm* out);
absl::StatusOr<FrameInfo> FromProto(const v1::Frame& frame);

}  // namespace client
}  // namespace frametree

#endif  // FRAMETREE_CLIENT_CLIENT_H_
