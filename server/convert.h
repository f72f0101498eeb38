// Wire <-> core conversions, in one place. Every From* function validates what it reads and
// returns INVALID_ARGUMENT naming the field (a dotted path such as
// "operations[2].upsert.pose.rotation_translation.rotation"), the frame where known, and the
// reason. No math happens here beyond what a conversion needs.
#ifndef FRAMETREE_SERVER_CONVERT_H_
#define FRAMETREE_SERVER_CONVERT_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/frame_tree_types.h"
#include "frametree/core/rigid_transform.h"
#include "frametree/v1/frametree.pb.h"
#include "google/protobuf/duration.pb.h"
#include "google/protobuf/timestamp.pb.h"

namespace frametree::server {

// Limits the server enforces on requests (set from flags).
struct RequestLimits {
  int max_batch_operations = 10'000;
  int max_samples_per_frame_op = 10'000;
  int max_lookups_per_batch = 100'000;
  int max_compose_terms = 10'000;
};

// ValidateFrameName with the name (cut to valid UTF-8) and the field in the detail.
absl::Status CheckFrameName(absl::string_view name, absl::string_view field);

// Time. Timestamps must have 0 <= nanos < 1e9 and fit int64 nanoseconds (years 1678-2262).
absl::StatusOr<TimeNs> FromProto(const google::protobuf::Timestamp& t, absl::string_view field);
google::protobuf::Timestamp ToTimestamp(TimeNs t);
// Durations must be >= 0, with nanos of the same sign as seconds, and fit int64 nanoseconds.
absl::StatusOr<TimeNs> FromProto(const google::protobuf::Duration& d, absl::string_view field);
google::protobuf::Duration ToDuration(TimeNs d);

// Geometry.
absl::StatusOr<Vector3> FromProto(const v1::Vector3& v, absl::string_view field);
// A rotation: finite, not all zero (an unset Quaternion), unit within
// RigidTransform::kUnitNormTolerance (then re-normalised).
absl::StatusOr<Quaternion> RotationFromProto(const v1::Quaternion& q, absl::string_view field);
absl::StatusOr<RigidTransform> FromProto(const v1::TransformInput& in, absl::string_view field);
void ToProto(const RigidTransform& X, v1::Transform* out);
void ToProto(const Vector3& v, v1::Vector3* out);
void ToProto(const Quaternion& q, v1::Quaternion* out);

// Writes. `frame`/`field` of errors are filled; frame names are checked by the core as well.
//
// The fields of an upsert the request left unset keep the stored frame's values, which are
// known only on the revision the batch applies to: the conversion puts provisional values in
// (parent "", the kind a new frame would get, the tree's default history limits) and lists
// the upserts that need ResolveUnset.
struct UnsetFields {
  size_t op = 0;                // the index in the batch
  bool parent = false;          // keep the parent (a new frame: a root)
  bool kind = false;            // keep the kind (a new frame: the provisional one)
  bool history_window = false;  // history limits set, but not their window: keep it
  bool max_samples = false;     // ... or not their sample count: keep it
};
absl::StatusOr<WriteBatch> FromProto(const v1::PutFramesRequest& request,
                                     const RequestLimits& limits,
                                     std::vector<UnsetFields>* unset = nullptr);
absl::StatusOr<WriteBatch> FromProto(const v1::DeleteFramesRequest& request,
                                     const RequestLimits& limits,
                                     std::vector<UnsetFields>* unset = nullptr);
// Fills the unset fields of `batch` from `base` (the frame as stored), or, for a frame that
// does not exist there, with a new frame's values (`defaults`: the tree's history limits).
// Repeatable: it overwrites what an earlier run filled in.
void ResolveUnset(const Snapshot& base, const HistoryLimits& defaults,
                  const std::vector<UnsetFields>& unset, WriteBatch& batch);

// Reads.
struct LookupSpec {
  std::string target;
  std::string source;
  LookupTime time;
  // Time travel: set when the request names a fixed frame.
  std::string fixed_frame;
  LookupTime source_time;
  LookupOptions options;
  // The request field the lookup came from ("" for a Lookup, "lookups[3]", "terms[1].lookup"):
  // errors name their fields under it.
  std::string field;
};
absl::StatusOr<LookupSpec> FromProto(const v1::LookupRequest& request, absl::string_view field);
absl::StatusOr<LookupResult> RunLookup(const Snapshot& snapshot, const LookupSpec& spec);
void ToProto(const LookupResult& result, v1::LookupResponse* out);

// Orders frames by depth (parents before children), by name within a depth when they came
// sorted by name.
void SortParentsFirst(std::vector<FrameRecord>& frames);
void ToProto(const FrameRecord& record, v1::Frame* out);
void ToProto(const ChangeEvent& event, const Snapshot* after, v1::WatchTreeEvent* out);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_CONVERT_H_
