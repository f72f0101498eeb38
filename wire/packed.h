// The arrays of an Apply: points and vectors as packed x,y,z triples of doubles, poses as
// repeated transforms. The checks name the element at fault ("points[4]", "poses[2]").
#ifndef FRAMETREE_WIRE_PACKED_H_
#define FRAMETREE_WIRE_PACKED_H_

#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "frametree/core/rigid_transform.h"
#include "frametree/core/vector3.h"
#include "frametree/v1/frametree.pb.h"
#include "google/protobuf/repeated_field.h"

namespace frametree::wire {

using PackedDoubles = google::protobuf::RepeatedField<double>;

// A whole number of x,y,z triples.
absl::Status CheckTriples(const PackedDoubles& values, absl::string_view field);
// Every number finite.
absl::Status CheckFinite(const PackedDoubles& values, absl::string_view field);
// The request's points and vectors: triples first (both), then finite (both).
absl::Status CheckApplyArrays(const v1::ApplyRequest& request);
// The request's poses X_BC, each checked as a TransformInput named "poses[i]".
absl::StatusOr<std::vector<RigidTransform>> PosesFromProto(const v1::ApplyRequest& request);

// Vectors as packed triples, and back (a trailing partial triple is dropped).
void AppendTriples(const std::vector<Vector3>& vectors, PackedDoubles* out);
std::vector<Vector3> Triples(const PackedDoubles& values);

}  // namespace frametree::wire

#endif  // FRAMETREE_WIRE_PACKED_H_
