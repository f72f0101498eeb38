// Hamilton quaternions q = w + xi + yj + zk (ij = k), the rotation part of every transform.
#ifndef FRAMETREE_CORE_QUATERNION_H_
#define FRAMETREE_CORE_QUATERNION_H_

#include <array>
#include <cmath>

#include "frametree/core/dq_kernels.h"
#include "frametree/core/vector3.h"

namespace frametree {

// Row-major 3x3 matrix: m[row][col].
using Matrix3 = std::array<std::array<double, 3>, 3>;

// Angle (radians) and unit axis of a rotation; angle in [0, π].
struct AxisAngle {
  Vector3 axis;  // Unit; (1, 0, 0) when angle == 0.
  double angle = 0;
};

// Roll (about x), pitch (about y), yaw (about z), radians; R = Rz(yaw) Ry(pitch) Rx(roll).
struct RollPitchYaw {
  double roll = 0;
  double pitch = 0;
  double yaw = 0;
};

// A quaternion w + xi + yj + zk with Hamilton's product (i² = j² = k² = ijk = −1). Components
// are named, never indexed: external orders ((x, y, z, w) in ROS/scipy) are converted by name.
// Functions documented as "for a unit quaternion" assume |q| = 1 to round-off and do not
// check it; rotations are normalised by the factories that take user input.
class Quaternion {
 public:
  // The identity rotation 1 + 0i + 0j + 0k.
  constexpr Quaternion() = default;
  constexpr Quaternion(double w, double x, double y, double z) : w_(w), x_(x), y_(y), z_(z) {}
  // w + v (scalar part w, vector part v).
  constexpr Quaternion(double w, const Vector3& v) : w_(w), x_(v.x), y_(v.y), z_(v.z) {}

  static constexpr Quaternion Identity() { return Quaternion(1, 0, 0, 0); }
  // The pure quaternion 0 + v, the embedding of a 3-vector.
  static constexpr Quaternion Pure(const Vector3& v) { return Quaternion(0, v); }

  constexpr double w() const { return w_; }
  constexpr double x() const { return x_; }
  constexpr double y() const { return y_; }
  constexpr double z() const { return z_; }
  constexpr Vector3 vec() const { return {x_, y_, z_}; }

  // Hamilton product (kernels::HamiltonProduct).
  constexpr Quaternion operator*(const Quaternion& b) const {
    return kernels::HamiltonProduct(*this, b);
  }
  constexpr Quaternion operator+(const Quaternion& b) const {
    return {w_ + b.w_, x_ + b.x_, y_ + b.y_, z_ + b.z_};
  }
  constexpr Quaternion operator-(const Quaternion& b) const {
    return {w_ - b.w_, x_ - b.x_, y_ - b.y_, z_ - b.z_};
  }
  constexpr Quaternion operator-() const { return {-w_, -x_, -y_, -z_}; }
  constexpr Quaternion operator*(double s) const { return {w_ * s, x_ * s, y_ * s, z_ * s}; }

  // q† = w − xi − yj − zk. (pq)† = q†p†.
  constexpr Quaternion Conjugate() const { return {w_, -x_, -y_, -z_}; }
  // 4-vector dot product.
  constexpr double Dot(const Quaternion& b) const {
    return w_ * b.w_ + x_ * b.x_ + y_ * b.y_ + z_ * b.z_;
  }
  constexpr double SquaredNorm() const { return Dot(*this); }
  double Norm() const { return std::sqrt(SquaredNorm()); }
  // q/|q|. Precondition: q finite and non-zero (the identity is returned for q = 0).
  Quaternion Normalized() const {
    const double n = Norm();
    if (!(n > 0)) return Identity();
    const double inv = 1.0 / n;
    return *this * inv;
  }
  bool IsFinite() const {
    return std::isfinite(w_) && std::isfinite(x_) && std::isfinite(y_) && std::isfinite(z_);
  }
  // The same rotation with w ≥ 0 (if w = 0: the first non-zero of x, y, z positive).
  Quaternion Canonicalized() const;

  // r v r† for a unit quaternion r (the rotated vector), computed as
  // v + w·t + u×t with t = 2 u×v, u the vector part.
  constexpr Vector3 Rotate(const Vector3& v) const {
    const Vector3 u = vec();
    const Vector3 t = u.Cross(v) * 2.0;
    return v + t * w_ + u.Cross(t);
  }

  // Rotation by `angle_rad` about `unit_axis` (precondition: |unit_axis| = 1).
  static Quaternion FromAxisAngle(const Vector3& unit_axis, double angle_rad);
  // For a unit quaternion: angle in [0, π] (atan2-based, exact near 0) and unit axis.
  AxisAngle ToAxisAngle() const;

  // Z-Y-X Euler angles as in ROS/tf2 setRPY: q = qz(yaw) qy(pitch) qx(roll).
  static Quaternion FromRollPitchYaw(double roll, double pitch, double yaw);
  // Inverse of FromRollPitchYaw, pitch in [−π/2, π/2]. At gimbal lock (|pitch| = π/2) roll
  // is reported as 0 and the whole rotation about z goes into yaw.
  RollPitchYaw ToRollPitchYaw() const;

  // Rotation matrix of a unit quaternion.
  Matrix3 ToRotationMatrix() const;
  // Unit quaternion of a rotation matrix (Shepperd's method; precondition: R orthonormal,
  // det R = +1; the result is normalised).
  static Quaternion FromRotationMatrix(const Matrix3& m);

  // Rotation vector (angle · axis, |result| ≤ π) of a unit quaternion: the principal log,
  // log q = ½ result as a pure quaternion. q and −q have the same log.
  Vector3 Log() const;
  // Unit quaternion of a rotation vector: exp(½ rotation_vector).
  static Quaternion Exp(const Vector3& rotation_vector);

  // Spherical interpolation between unit quaternions on the shortest path: a at t = 0, ±b at
  // t = 1, constant angular speed. Computed as a exp(t log(a† b')), exact near 0 and π.
  static Quaternion Slerp(const Quaternion& a, const Quaternion& b, double t);

  // Rotation angle in [0, π] between two unit quaternions, sign-insensitive.
  double AngleTo(const Quaternion& other) const;

 private:
  double w_ = 1;
  double x_ = 0;
  double y_ = 0;
  double z_ = 0;
};

constexpr Quaternion operator*(double s, const Quaternion& q) { return q * s; }

}  // namespace frametree

#endif  // FRAMETREE_CORE_QUATERNION_H_
