// Plain value types of the frame tree: write batches, change events, frame records and lookup
// answers. All of them are copyable values with public fields, so a store can serialise them
// and a server can convert them to and from its wire types. See docs/semantics.md.
#ifndef FRAMETREE_CORE_FRAME_TREE_TYPES_H_
#define FRAMETREE_CORE_FRAME_TREE_TYPES_H_

#include <cstdint>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "absl/status/status.h"
#include "frametree/core/rigid_transform.h"

namespace frametree {

// Time is int64 nanoseconds since the Unix epoch (what google.protobuf.Timestamp carries).
using TimeNs = int64_t;

// A frame's index in a snapshot; stable while the frame exists (see Snapshot::Find).
using FrameId = int32_t;
inline constexpr FrameId kNoFrame = -1;

// 10 s, the default history window of a dynamic edge.
inline constexpr TimeNs kDefaultHistoryWindowNs = 10'000'000'000;
// The default bound on the number of samples kept per dynamic edge.
inline constexpr int32_t kDefaultMaxSamples = 1000;

enum class FrameKind : uint8_t {
  kStatic = 0,   // one pose X_PC, valid at all times
  kDynamic = 1,  // stamped samples of X_PC, interpolated between
};

// How much history a dynamic edge keeps: samples with stamp >= newest - window_ns, and at
// most max_samples of them (the oldest go first).
struct HistoryLimits {
  TimeNs window_ns = kDefaultHistoryWindowNs;
  int32_t max_samples = kDefaultMaxSamples;
};

// One input pose X_PC of a frame C relative to its parent P. `stamp_ns` unset: the commit time
// of the batch (dynamic frames); ignored for static frames.
struct PoseInput {
  std::optional<TimeNs> stamp_ns;
  RigidTransform X_PC = RigidTransform::Identity();
};

// One stored sample of a dynamic edge.
struct Sample {
  TimeNs stamp_ns = 0;
  RigidTransform X_PC = RigidTransform::Identity();
};

// Creates frame `name` or updates it (an upsert, like tf2's setTransform).
//  * New frame: `parent` must exist ("" makes it a root), `kind` as given.
//  * Existing frame, same parent and kind: a static frame's pose is replaced; a dynamic
//    frame's samples are inserted into its history.
//  * Existing frame, other parent (a re-parent) or other kind: its history is cleared and
//    replaced by `poses`. Re-parenting under itself or a descendant is FAILED_PRECONDITION.
// A static frame takes one pose, or none: then an existing static frame keeps its pose (also
// when re-parented), a new root is the identity, anything else is INVALID_ARGUMENT. A dynamic
// frame takes zero or more.
struct PutFrame {
  std::string name;
  std::string parent;  // "" = a root
  FrameKind kind = FrameKind::kStatic;
  std::vector<PoseInput> poses;
  // Dynamic frames only. Unset: keep the current value (none for a new frame); 0: remove;
  // > 0: the frame is deleted when no sample has arrived for this long (commit time).
  std::optional<TimeNs> ttl_ns;
  // Dynamic frames only. Unset: keep the current limits (the tree's defaults for a new frame).
  std::optional<HistoryLimits> history;
};

// Moves a frame by a transform Δ, on its newest value, inside the batch.
//  * kInParent: X_PC ← Δ · X_PC (Δ expressed in the parent P), i.e. Q₁ → Q₂ Q₁.
//  * kInFrame:  X_PC ← X_PC · Δ (Δ expressed in the frame C itself).
// A static frame's pose is replaced. A dynamic frame gets a new sample at `stamp_ns` (unset:
// the commit time) computed from its newest sample; it needs at least one sample.
struct MoveFrame {
  enum class Side : uint8_t { kInParent = 0, kInFrame = 1 };
  std::string name;
  RigidTransform delta = RigidTransform::Identity();
  Side side = Side::kInParent;
  std::optional<TimeNs> stamp_ns;
};

// Deletes a frame. A frame with children needs `recursive` (which deletes its subtree),
// else FAILED_PRECONDITION.
struct DeleteFrame {
  std::string name;
  bool recursive = false;
};

using FrameOp = std::variant<PutFrame, MoveFrame, DeleteFrame>;

// A write: operations applied in order, atomically (all or none), as one new revision.
struct WriteBatch {
  std::vector<FrameOp> ops;
  // Compare-and-set: commit only if the tree is at this revision, else ABORTED.
  std::optional<int64_t> expected_revision;
  // Who makes the change (a client-given string, as in tf2; later the credential's name).
  std::string authority;
};

enum class ChangeKind : uint8_t {
  kCreated = 0,     // a new frame
  kUpdated = 1,     // pose replaced, samples added or corrected, limits or TTL changed
  kReparented = 2,  // new parent; its history was cleared
  kRetyped = 3,     // static <-> dynamic; its history was cleared
  kDeleted = 4,     // deleted by a DeleteFrame (or as part of a recursive delete)
  kExpired = 5,     // deleted because its TTL elapsed (or as a descendant of such a frame)
};

// One frame's change in a revision. A frame appears at most once per event, with the
// strongest kind (created/deleted/expired > reparented/retyped > updated).
struct FrameChange {
  std::string frame;
  ChangeKind kind = ChangeKind::kUpdated;
  // The parent after the change ("" for a root); for a deleted or expired frame, its last parent.
  std::string parent;
};

// Why a revision exists.
enum class EventSource : uint8_t {
  kBatch = 0,   // a WriteBatch given to FrameTree::Commit
  kExpiry = 1,  // FrameTree::ExpireStale deleted frames whose TTL elapsed
};

// One committed revision, in order, with everything needed to replay it: `batch` is the batch
// as applied (unstamped poses carry the commit time; for kExpiry, recursive DeleteFrames of
// the expired frames). Replaying the events 1..n with FrameTree::Replay rebuilds revision n.
struct ChangeEvent {
  int64_t revision = 0;
  TimeNs commit_time_ns = 0;
  EventSource source = EventSource::kBatch;
  std::string authority;
  WriteBatch batch;
  std::vector<FrameChange> changes;  // in the order the batch first touched each frame
};

// The full state of one frame: for ListFrames/GetFrame and for FrameTree::Restore.
struct FrameRecord {
  std::string name;
  std::string parent;  // "" for a root
  FrameKind kind = FrameKind::kStatic;
  // Static: one sample (stamp 0). Dynamic: the history, oldest first (empty when not asked
  // for, see Snapshot::GetFrame).
  std::vector<Sample> samples;
  std::optional<TimeNs> ttl_ns;
  HistoryLimits history;
  std::string authority;          // who made the last change
  int64_t modified_revision = 0;  // the last revision that changed this frame
  TimeNs last_arrival_ns = 0;     // commit time of the last pose written (TTL clock)
  int32_t depth = 0;              // 0 for a root
  int32_t child_count = 0;
};

// When a lookup evaluates the dynamic edges on its path.
struct LookupTime {
  enum class Mode : uint8_t {
    kLatest = 0,        // each edge's newest sample, no interpolation
    kLatestCommon = 1,  // tf2's time 0: the newest time every dynamic edge on the path covers
    kAt = 2,            // each edge interpolated at time_ns
  };
  Mode mode = Mode::kLatest;
  TimeNs time_ns = 0;  // kAt only

  static LookupTime Latest() { return {Mode::kLatest, 0}; }
  static LookupTime LatestCommon() { return {Mode::kLatestCommon, 0}; }
  static LookupTime At(TimeNs t) { return {Mode::kAt, t}; }
};

enum class Interpolation : uint8_t {
  kScLerp = 0,     // screw motion between the bracketing samples (default)
  kSlerpLerp = 1,  // tf2's: slerp of the rotations, lerp of the translations
};

struct LookupOptions {
  Interpolation interpolation = Interpolation::kScLerp;
  bool want_path = false;  // fill LookupResult::path
};

// The answer to a lookup of X_TS (target T, source S).
struct LookupResult {
  RigidTransform X_TS = RigidTransform::Identity();  // p_T = X_TS p_S
  // The time used: kAt: the given time; kLatestCommon: the common time; kLatest: the oldest
  // of the newest stamps used. Unset when the path has no dynamic edge. For time travel, the
  // target leg's time (`source_time_ns` holds the source leg's).
  std::optional<TimeNs> time_ns;
  std::optional<TimeNs> source_time_ns;  // time travel only
  int64_t revision = 0;                  // the revision read
  // On request: the frames from the source up to the nearest common ancestor and down to the
  // target (for time travel: source .. fixed .. target), e.g. {"S", "A", "root", "B", "T"}.
  std::vector<std::string> path;
};

}  // namespace frametree

#endif  // FRAMETREE_CORE_FRAME_TREE_TYPES_H_
