#include "frametree/core/rigid_transform.h"

#include <cmath>
#include <limits>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "frametree/core/dq_kernels.h"
#include "frametree/core/status_macros.h"

namespace frametree {
namespace {

bool IsFinite(const Matrix34& m) {
  for (const auto& row : m) {
    for (double v : row) {
      if (!std::isfinite(v)) return false;
    }
  }
  return true;
}

}  // namespace

absl::StatusOr<RigidTransform> RigidTransform::FromRotationTranslationChecked(
    const Quaternion& rotation, const Vector3& translation) {
  if (!rotation.IsFinite() || !translation.IsFinite()) {
    return absl::InvalidArgumentError("rotation or translation is not finite");
  }
  const double n = rotation.Norm();
  if (!(std::abs(n - 1.0) <= kUnitNormTolerance)) {
    return absl::InvalidArgumentError(absl::StrCat("rotation quaternion is not unit: |q| = ", n,
                                                   " (tolerance ", kUnitNormTolerance, ")"));
  }
  return FromRotationTranslation(rotation, translation);
}

RigidTransform RigidTransform::FromTranslationThenRotation(const Vector3& translation,
                                                           const Quaternion& rotation) {
  const Quaternion r = rotation.Normalized();
  return RigidTransform(DualQuaternion(r, r * Quaternion::Pure(translation * 0.5)));
}

absl::StatusOr<RigidTransform> RigidTransform::FromDualQuaternion(const DualQuaternion& q) {
  if (!q.IsFinite()) return absl::InvalidArgumentError("dual quaternion is not finite");
  const double n = q.real().Norm();
  if (!(std::abs(n - 1.0) <= kUnitNormTolerance)) {
    return absl::InvalidArgumentError(
        absl::StrCat("real part is not unit: |r| = ", n, " (tolerance ", kUnitNormTolerance, ")"));
  }
  const double rd = q.real().Dot(q.dual());
  if (!(std::abs(rd) <= kOrthogonalityTolerance * (1.0 + q.dual().Norm()))) {
    return absl::InvalidArgumentError(
        absl::StrCat("r.d = ", rd, " is not 0: not a rigid transform"));
  }
  return RigidTransform(q).Normalized();
}

absl::StatusOr<RigidTransform> RigidTransform::FromStoredDualQuaternion(const DualQuaternion& q) {
  FRAMETREE_RETURN_IF_ERROR(FromDualQuaternion(q).status());
  return RigidTransform(q);
}

absl::StatusOr<RigidTransform> RigidTransform::FromMatrix34(const Matrix34& m) {
  if (!IsFinite(m)) return absl::InvalidArgumentError("matrix is not finite");
  double worst = 0;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      const double dot = m[0][i] * m[0][j] + m[1][i] * m[1][j] + m[2][i] * m[2][j];
      worst = std::max(worst, std::abs(dot - (i == j ? 1.0 : 0.0)));
    }
  }
  const double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                     m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                     m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  if (!(worst <= kOrthonormalityTolerance)) {
    return absl::InvalidArgumentError(
        absl::StrCat("rotation block is not orthonormal: max |R^T R - I| = ", worst));
  }
  if (!(det > 0)) return absl::InvalidArgumentError("rotation block is a reflection");
  const Matrix3 rot{
      {{m[0][0], m[0][1], m[0][2]}, {m[1][0], m[1][1], m[1][2]}, {m[2][0], m[2][1], m[2][2]}}};
  return FromUnitRotationTranslation(Quaternion::FromRotationMatrix(rot),
                                     Vector3(m[0][3], m[1][3], m[2][3]));
}

absl::StatusOr<RigidTransform> RigidTransform::FromMatrix4(const Matrix4& m) {
  for (int j = 0; j < 4; ++j) {
    const double expected = j == 3 ? 1.0 : 0.0;
    if (!(std::abs(m[3][j] - expected) <= kOrthonormalityTolerance)) {
      return absl::InvalidArgumentError("last row of a 4x4 transform must be [0 0 0 1]");
    }
  }
  return FromMatrix34(Matrix34{m[0], m[1], m[2]});
}

absl::StatusOr<RigidTransform> RigidTransform::FromScrew(const ScrewParameters& s) {
  if (!s.axis.IsFinite() || !s.moment.IsFinite() || !std::isfinite(s.angle) ||
      !std::isfinite(s.distance)) {
    return absl::InvalidArgumentError("screw parameters are not finite");
  }
  // Both checks are relative to the sizes involved; 1e-6 accepts printed decimals.
  if (!(std::abs(s.axis.Norm() - 1.0) <= 1e-6)) {
    return absl::InvalidArgumentError("screw axis is not a unit vector");
  }
  if (!(std::abs(s.axis.Dot(s.moment)) <= 1e-6 * (1.0 + s.moment.Norm()))) {
    return absl::InvalidArgumentError("screw moment is not perpendicular to the axis");
  }
  const Vector3 l = s.axis.Normalized();
  const Vector3 m = s.moment - l * l.Dot(s.moment);
  const double c = std::cos(0.5 * s.angle), sn = std::sin(0.5 * s.angle);
  // Q = cos(θ̂/2) + ŝ sin(θ̂/2) with θ̂ = θ + εd, ŝ = l + εm.
  const Quaternion real(c, l * sn);
  const Quaternion dual(-0.5 * s.distance * sn, m * sn + l * (0.5 * s.distance * c));
  return RigidTransform(DualQuaternion(real, dual)).Normalized();
}

RigidTransform RigidTransform::Exp(const Twist& twist) {
  const Vector3& w = twist.angular;
  const Vector3& v = twist.linear;
  const double theta2 = w.SquaredNorm();
  const double theta = std::sqrt(theta2);
  // t = V v, V = I + A ŵ + B ŵ², A = (1 − cos θ)/θ², B = (θ − sin θ)/θ³.
  double a, b;
  if (theta < 1e-2) {
    // Taylor to θ⁶: the first omitted terms are < 1e-16 / 3.6e6 of the leading ones.
    const double t4 = theta2 * theta2;
    a = 0.5 - theta2 / 24.0 + t4 / 720.0 - t4 * theta2 / 40320.0;
    b = 1.0 / 6.0 - theta2 / 120.0 + t4 / 5040.0 - t4 * theta2 / 362880.0;
  } else {
    const double sh = std::sin(0.5 * theta);
    a = 2.0 * sh * sh / theta2;  // 1 − cos θ without cancellation
    b = (theta - std::sin(theta)) / (theta2 * theta);
  }
  const Vector3 wxv = w.Cross(v);
  const Vector3 t = v + wxv * a + w.Cross(wxv) * b;
  return FromUnitRotationTranslation(Quaternion::Exp(w), t);
}

absl::Status RigidTransform::TransformPoints(absl::Span<const Vector3> points_B,
                                             absl::Span<Vector3> points_A) const {
  if (points_B.size() != points_A.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "TransformPoints: ", points_B.size(), " input points but ", points_A.size(), " outputs"));
  }
  const Matrix34 m = ToMatrix34();
  const double m00 = m[0][0], m01 = m[0][1], m02 = m[0][2], m03 = m[0][3];
  const double m10 = m[1][0], m11 = m[1][1], m12 = m[1][2], m13 = m[1][3];
  const double m20 = m[2][0], m21 = m[2][1], m22 = m[2][2], m23 = m[2][3];
  const Vector3* in = points_B.data();
  Vector3* out = points_A.data();
  const size_t n = points_B.size();
  for (size_t i = 0; i < n; ++i) {
    const double x = in[i].x, y = in[i].y, z = in[i].z;
    out[i] = Vector3(m00 * x + m01 * y + m02 * z + m03, m10 * x + m11 * y + m12 * z + m13,
                     m20 * x + m21 * y + m22 * z + m23);
  }
  return absl::OkStatus();
}

Matrix34 RigidTransform::ToMatrix34() const {
  const Matrix3 r = q_.real().ToRotationMatrix();
  const Vector3 t = translation();
  return Matrix34{{{r[0][0], r[0][1], r[0][2], t.x},
                   {r[1][0], r[1][1], r[1][2], t.y},
                   {r[2][0], r[2][1], r[2][2], t.z}}};
}

Matrix4 RigidTransform::ToMatrix4() const {
  const Matrix34 m = ToMatrix34();
  return Matrix4{m[0], m[1], m[2], {0.0, 0.0, 0.0, 1.0}};
}

ScrewParameters RigidTransform::ToScrew() const {
  const Quaternion r = q_.real().Canonicalized();
  const Vector3 t = translation();
  const Vector3 u = r.vec();
  const double s = u.Norm();
  ScrewParameters screw;
  if (s == 0) {
    // Pure translation (or identity): a screw of infinite pitch along t.
    const double dist = t.Norm();
    screw.angle = 0;
    screw.distance = dist;
    screw.axis = dist > 0 ? t / dist : Vector3::UnitX();
    screw.pitch = dist > 0 ? std::numeric_limits<double>::infinity() : 0.0;
    screw.moment = Vector3();
    return screw;
  }
  const Vector3 l = u / s;
  screw.axis = l;
  screw.angle = 2.0 * std::atan2(s, r.w());
  screw.distance = t.Dot(l);
  screw.pitch = screw.distance / screw.angle;
  // m = ½ (t × l + cot(θ/2) (t − (t·l) l)), cot(θ/2) = w/s.
  const Vector3 t_perp = t - l * screw.distance;
  screw.moment = (t.Cross(l) + t_perp * (r.w() / s)) * 0.5;
  return screw;
}

Twist RigidTransform::Log() const {
  // Canonical sign: the shorter screw, and a sign-independent choice at exactly π.
  const Quaternion r = q_.real().Canonicalized();
  const Vector3 t = translation();  // Sign-independent.
  const Vector3 u = r.vec();
  const double s = u.Norm();
  const double half = std::atan2(s, r.w());  // θ/2 in [0, π/2]
  const double theta = 2.0 * half;
  Twist twist;
  twist.angular = s == 0 ? Vector3() : u * (theta / s);
  // v = V⁻¹ t = c t + k (t·ω) ω − ½ ω × t, c = (θ/2) cot(θ/2), k = (1 − c)/θ².
  const double c = s == 0 ? 1.0 : r.w() * (half / s);
  double k;
  if (theta < 1e-2) {
    // Taylor of (1 − c)/θ² to θ⁴; the omitted θ⁶ term is < 1e-16 of the leading one.
    const double t2 = theta * theta;
    k = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0;
  } else {
    k = (1.0 - c) / (theta * theta);
  }
  const Vector3& w = twist.angular;
  twist.linear = t * c + w * (k * t.Dot(w)) - w.Cross(t) * 0.5;
  return twist;
}

RigidTransform RigidTransform::Power(double tau) const {
  const Twist twist = Log();
  return Exp(Twist{twist.angular * tau, twist.linear * tau});
}

RigidTransform RigidTransform::ScLerp(const RigidTransform& a, const RigidTransform& b,
                                      double tau) {
  if (tau == 0) return a;
  if (tau == 1) return b;
  return RigidTransform(kernels::ScLerp(a.q_, b.q_, tau)).Normalized();
}

RigidTransform RigidTransform::SlerpLerp(const RigidTransform& a, const RigidTransform& b,
                                         double tau) {
  if (tau == 0) return a;
  if (tau == 1) return b;
  return RigidTransform(kernels::SlerpLerp(a.q_, b.q_, tau));
}

RigidTransform RigidTransform::Normalized() const {
  const double n = q_.real().Norm();
  const double inv = 1.0 / n;
  const Quaternion r = q_.real() * inv;
  const Quaternion d = q_.dual() * inv;
  return RigidTransform(DualQuaternion(r, d - r * r.Dot(d)));
}

RigidTransform RigidTransform::Canonicalized() const {
  return kernels::NeedsSignFlip(q_.real()) ? RigidTransform(-q_) : *this;
}

bool RigidTransform::IsApprox(const RigidTransform& other, double rot_tol_rad,
                              double trans_tol_m) const {
  return RotationAngleTo(other) <= rot_tol_rad && TranslationDistanceTo(other) <= trans_tol_m;
}

double RigidTransform::RotationAngleTo(const RigidTransform& other) const {
  return q_.real().AngleTo(other.q_.real());
}

double RigidTransform::TranslationDistanceTo(const RigidTransform& other) const {
  return (other.translation() - translation()).Norm();
}

}  // namespace frametree
