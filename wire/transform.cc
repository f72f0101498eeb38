#include "wire/transform.h"

#include <cmath>
#include <initializer_list>

#include "absl/strings/str_cat.h"
#include "frametree/core/dual_quaternion.h"
#include "wire/error_detail.h"

namespace frametree::wire {
namespace {

bool AllFinite(std::initializer_list<double> values) {
  for (double v : values) {
    if (!std::isfinite(v)) return false;
  }
  return true;
}

}  // namespace

absl::StatusOr<Vector3> FromProto(const v1::Vector3& v, absl::string_view field) {
  if (!AllFinite({v.x(), v.y(), v.z()})) {
    return InvalidField(field, "",
                        absl::StrCat("not finite (", v.x(), ", ", v.y(), ", ", v.z(), ")"));
  }
  return Vector3(v.x(), v.y(), v.z());
}

void ToProto(const Vector3& v, v1::Vector3* out) {
  out->set_x(v.x);
  out->set_y(v.y);
  out->set_z(v.z);
}

absl::StatusOr<Quaternion> RotationFromProto(const v1::Quaternion& q, absl::string_view field) {
  if (!AllFinite({q.w(), q.x(), q.y(), q.z()})) {
    return InvalidField(field, "", "has a NaN or infinite component");
  }
  if (q.w() == 0 && q.x() == 0 && q.y() == 0 && q.z() == 0) {
    return InvalidField(field, "", "is all zeros (unset); the identity rotation is w=1, x=y=z=0");
  }
  const double norm = std::sqrt(q.w() * q.w() + q.x() * q.x() + q.y() * q.y() + q.z() * q.z());
  if (std::abs(norm - 1.0) > RigidTransform::kUnitNormTolerance) {
    return InvalidField(field, "",
                        absl::StrCat("is not a unit quaternion: |q| = ", norm, ", allowed 1 ± ",
                                     RigidTransform::kUnitNormTolerance));
  }
  return Quaternion(q.w() / norm, q.x() / norm, q.y() / norm, q.z() / norm);
}

Quaternion FromProto(const v1::Quaternion& q) { return Quaternion(q.w(), q.x(), q.y(), q.z()); }

void ToProto(const Quaternion& q, v1::Quaternion* out) {
  out->set_w(q.w());
  out->set_x(q.x());
  out->set_y(q.y());
  out->set_z(q.z());
}

absl::StatusOr<RigidTransform> FromProto(const v1::TransformInput& in, absl::string_view field) {
  switch (in.form_case()) {
    case v1::TransformInput::kRotationTranslation: {
      // Field names are built only for an error (a batch converts thousands of valid poses):
      // a failed check is repeated with its field's name.
      auto base = [field](absl::string_view leaf) {
        return absl::StrCat(field, ".rotation_translation", leaf);
      };
      const v1::RotationTranslation& rt = in.rotation_translation();
      if (!rt.has_rotation()) {
        return InvalidField(base(".rotation"), "", "unset; the identity rotation is w=1, x=y=z=0");
      }
      absl::StatusOr<Quaternion> r = RotationFromProto(rt.rotation(), "");
      if (!r.ok()) return RotationFromProto(rt.rotation(), base(".rotation")).status();
      absl::StatusOr<Vector3> t = FromProto(rt.translation(), "");
      if (!t.ok()) return FromProto(rt.translation(), base(".translation")).status();
      return RigidTransform::FromUnitRotationTranslation(*r, *t);
    }
    case v1::TransformInput::kDualQuaternion: {
      auto base = [field](absl::string_view leaf = "") {
        return absl::StrCat(field, ".dual_quaternion", leaf);
      };
      const v1::Quaternion& r = in.dual_quaternion().real();
      const v1::Quaternion& d = in.dual_quaternion().dual();
      if (!AllFinite({r.w(), r.x(), r.y(), r.z(), d.w(), d.x(), d.y(), d.z()})) {
        return InvalidField(base(), "", "has a NaN or infinite component");
      }
      if (r.w() == 0 && r.x() == 0 && r.y() == 0 && r.z() == 0) {
        return InvalidField(base(".real"), "",
                            "is all zeros (unset); the identity is real w=1, dual 0");
      }
      absl::StatusOr<RigidTransform> X =
          RigidTransform::FromDualQuaternion(DualQuaternion(FromProto(r), FromProto(d)));
      if (!X.ok()) return InvalidField(base(), "", X.status().message());
      return X;
    }
    case v1::TransformInput::FORM_NOT_SET:
      break;
  }
  return InvalidField(field, "", "unset: give rotation_translation or dual_quaternion");
}

absl::StatusOr<RigidTransform> FromProto(const v1::TransformInput& in) {
  if (in.has_dual_quaternion()) {
    return RigidTransform::FromDualQuaternion(DualQuaternion(
        FromProto(in.dual_quaternion().real()), FromProto(in.dual_quaternion().dual())));
  }
  const v1::Vector3& p = in.rotation_translation().translation();
  return RigidTransform::FromRotationTranslationChecked(
      FromProto(in.rotation_translation().rotation()), Vector3(p.x(), p.y(), p.z()));
}

void ToProto(const RigidTransform& X, v1::TransformInput* out) {
  v1::RotationTranslation* rt = out->mutable_rotation_translation();
  ToProto(X.rotation(), rt->mutable_rotation());
  ToProto(X.translation(), rt->mutable_translation());
}

void ToProto(const RigidTransform& X, v1::Transform* out) {
  const RigidTransform canonical = X.Canonicalized();
  const DualQuaternion& q = canonical.dual_quaternion();
  ToProto(q.real(), out->mutable_dual_quaternion()->mutable_real());
  ToProto(q.dual(), out->mutable_dual_quaternion()->mutable_dual());
  ToProto(q.real(), out->mutable_rotation());
  ToProto(canonical.translation(), out->mutable_translation());
}

absl::StatusOr<RigidTransform> FromProto(const v1::Transform& t) {
  if (!t.has_dual_quaternion()) return absl::InternalError("server sent a transform without value");
  return RigidTransform::FromDualQuaternion(
      DualQuaternion(FromProto(t.dual_quaternion().real()), FromProto(t.dual_quaternion().dual())));
}

}  // namespace frametree::wire
