// Geometry on the wire: Vector3, Quaternion, TransformInput (what a client sends: rotation +
// translation or a dual quaternion) and Transform (what a server answers: both forms).
// The FromProto functions that take a `field` check what a client sent (finite, unit within
// RigidTransform::kUnitNormTolerance, set) and name the field in their errors; the ones without
// read what a server wrote.
#ifndef FRAMETREE_WIRE_TRANSFORM_H_
#define FRAMETREE_WIRE_TRANSFORM_H_

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "frametree/core/quaternion.h"
#include "frametree/core/rigid_transform.h"
#include "frametree/core/vector3.h"
#include "frametree/v1/frametree.pb.h"

namespace frametree::wire {

absl::StatusOr<Vector3> FromProto(const v1::Vector3& v, absl::string_view field);
void ToProto(const Vector3& v, v1::Vector3* out);

// A rotation: finite, not all zero (an unset Quaternion), unit within the tolerance (then
// re-normalised).
absl::StatusOr<Quaternion> RotationFromProto(const v1::Quaternion& q, absl::string_view field);
// The components as sent, unchecked.
Quaternion FromProto(const v1::Quaternion& q);
void ToProto(const Quaternion& q, v1::Quaternion* out);

// A client's transform, checked; errors name "<field>.rotation_translation.rotation", ...
absl::StatusOr<RigidTransform> FromProto(const v1::TransformInput& in, absl::string_view field);
// A transform a server sent (the samples of a tree event): only the core's own checks.
absl::StatusOr<RigidTransform> FromProto(const v1::TransformInput& in);
// As rotation + translation, the form a client sends.
void ToProto(const RigidTransform& X, v1::TransformInput* out);

// A reply's transform: canonical (w >= 0), as a dual quaternion and as rotation + translation.
void ToProto(const RigidTransform& X, v1::Transform* out);
// A reply's transform read back from its dual quaternion (INTERNAL if the server sent none).
absl::StatusOr<RigidTransform> FromProto(const v1::Transform& t);

}  // namespace frametree::wire

#endif  // FRAMETREE_WIRE_TRANSFORM_H_
