#include "frametree/core/quaternion.h"

#include <algorithm>
#include <cmath>

namespace frametree {

Quaternion Quaternion::Canonicalized() const {
  return kernels::NeedsSignFlip(*this) ? -*this : *this;
}

Quaternion Quaternion::FromAxisAngle(const Vector3& unit_axis, double angle_rad) {
  const double half = 0.5 * angle_rad;
  return Quaternion(std::cos(half), unit_axis * std::sin(half));
}

AxisAngle Quaternion::ToAxisAngle() const {
  const Quaternion q = Canonicalized();
  const Vector3 u = q.vec();
  const double s = u.Norm();
  if (s == 0) return AxisAngle{Vector3::UnitX(), 0.0};
  return AxisAngle{u / s, 2.0 * std::atan2(s, q.w())};
}

Quaternion Quaternion::FromRollPitchYaw(double roll, double pitch, double yaw) {
  const double cr = std::cos(0.5 * roll), sr = std::sin(0.5 * roll);
  const double cp = std::cos(0.5 * pitch), sp = std::sin(0.5 * pitch);
  const double cy = std::cos(0.5 * yaw), sy = std::sin(0.5 * yaw);
  // qz(yaw) * qy(pitch) * qx(roll), expanded.
  return Quaternion(cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                    cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy);
}

RollPitchYaw Quaternion::ToRollPitchYaw() const {
  const Matrix3 m = ToRotationMatrix();
  const double cos_pitch = std::hypot(m[0][0], m[1][0]);
  RollPitchYaw rpy;
  rpy.pitch = std::atan2(-m[2][0], cos_pitch);
  // Below this |cos(pitch)| the entries used for roll and yaw are round-off: gimbal lock.
  constexpr double kGimbalLock = 1e-12;
  if (cos_pitch > kGimbalLock) {
    rpy.roll = std::atan2(m[2][1], m[2][2]);
    rpy.yaw = std::atan2(m[1][0], m[0][0]);
  } else {
    rpy.roll = 0;
    rpy.yaw = std::atan2(-m[0][1], m[1][1]);
  }
  return rpy;
}

Matrix3 Quaternion::ToRotationMatrix() const {
  const double xx = x_ * x_, yy = y_ * y_, zz = z_ * z_;
  const double xy = x_ * y_, xz = x_ * z_, yz = y_ * z_;
  const double wx = w_ * x_, wy = w_ * y_, wz = w_ * z_;
  return Matrix3{{{1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)},
                  {2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)},
                  {2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)}}};
}

Quaternion Quaternion::FromRotationMatrix(const Matrix3& m) {
  const double trace = m[0][0] + m[1][1] + m[2][2];
  Quaternion q;
  // Shepperd: divide by the largest of 4w, 4x, 4y, 4z to avoid cancellation.
  if (trace >= m[0][0] && trace >= m[1][1] && trace >= m[2][2]) {
    const double s = 2.0 * std::sqrt(std::max(0.0, 1.0 + trace));  // 4w
    q = Quaternion(0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s,
                   (m[1][0] - m[0][1]) / s);
  } else if (m[0][0] >= m[1][1] && m[0][0] >= m[2][2]) {
    const double s = 2.0 * std::sqrt(std::max(0.0, 1.0 + m[0][0] - m[1][1] - m[2][2]));  // 4x
    q = Quaternion((m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s,
                   (m[0][2] + m[2][0]) / s);
  } else if (m[1][1] >= m[2][2]) {
    const double s = 2.0 * std::sqrt(std::max(0.0, 1.0 + m[1][1] - m[0][0] - m[2][2]));  // 4y
    q = Quaternion((m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s,
                   (m[1][2] + m[2][1]) / s);
  } else {
    const double s = 2.0 * std::sqrt(std::max(0.0, 1.0 + m[2][2] - m[0][0] - m[1][1]));  // 4z
    q = Quaternion((m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s,
                   0.25 * s);
  }
  return q.Normalized();
}

Vector3 Quaternion::Log() const {
  // The canonical sign makes the result sign-independent even at exactly π (w = 0).
  const Quaternion q = Canonicalized();
  const Vector3 u = q.vec();
  const double s = u.Norm();
  if (s == 0) return Vector3();
  // θ = 2 atan2(s, w): accurate for every angle (no acos); θ/s has no cancellation.
  return u * (2.0 * std::atan2(s, q.w()) / s);
}

Quaternion Quaternion::Exp(const Vector3& rotation_vector) {
  const double theta2 = rotation_vector.SquaredNorm();
  const double theta = std::sqrt(theta2);
  // sin(θ/2)/θ; Taylor below 1e-4, where the next term (θ⁴/3840) is < 1e-19.
  const double k = theta < 1e-4 ? 0.5 - theta2 / 48.0 : std::sin(0.5 * theta) / theta;
  return Quaternion(std::cos(0.5 * theta), rotation_vector * k);
}

Quaternion Quaternion::Slerp(const Quaternion& a, const Quaternion& b, double t) {
  if (t == 0) return a;
  if (t == 1) return kernels::NeedsSignFlip(a.Conjugate() * b) ? -b : b;
  return kernels::Slerp(a, b, t);
}

double Quaternion::AngleTo(const Quaternion& other) const {
  const Quaternion rel = Conjugate() * other;
  return 2.0 * std::atan2(rel.vec().Norm(), std::abs(rel.w()));
}

}  // namespace frametree
