// Rigid transforms (proper rigid motions of R³) stored as unit dual quaternions.
#ifndef FRAMETREE_CORE_RIGID_TRANSFORM_H_
#define FRAMETREE_CORE_RIGID_TRANSFORM_H_

#include <array>
#include <cmath>
#include <limits>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "frametree/core/dq_kernels.h"
#include "frametree/core/dual_quaternion.h"
#include "frametree/core/quaternion.h"
#include "frametree/core/vector3.h"

namespace frametree {

// Row-major matrices: m[row][col]. A Matrix34 is [R | t]; a Matrix4 adds the row [0 0 0 1].
using Matrix34 = std::array<std::array<double, 4>, 3>;
using Matrix4 = std::array<std::array<double, 4>, 4>;

// Screw parameters of a rigid motion: a rotation by `angle` about the line with direction
// `axis` and moment `moment` (= p × axis for any point p on the line), together with a
// translation `distance` along it. `pitch` = distance / angle (+∞ for a pure translation,
// where `axis` is the translation direction and angle = 0). The identity has angle = 0,
// distance = 0, axis = (1, 0, 0).
struct ScrewParameters {
  Vector3 axis = Vector3::UnitX();
  double angle = 0;     // Radians, in [0, π].
  double distance = 0;  // Metres along `axis`.
  double pitch = 0;     // Metres per radian; +∞ when angle = 0 and distance ≠ 0.
  Vector3 moment;       // Metres; 0 for a line through the origin or a pure translation.
};

// The twist (element of se(3)) whose exponential is a transform: angular part ω (rotation
// vector, radians) and linear part v (metres), such that exp(τ·twist) is the constant-speed
// screw motion. For X = exp(ω, v): the DQ log is ½(ω + εv).
struct Twist {
  Vector3 angular;
  Vector3 linear;
};

// A rigid transform X_AB: maps coordinates of a point expressed in frame B to its coordinates
// in frame A, p_A = X_AB * p_B, i.e. p ↦ R p + t (rotation first, then translation). It is
// held as a unit dual quaternion Q = r + ε½ t r (|r| = 1, r·d = 0); the factories establish
// this invariant and every operation keeps it to round-off. Q and −Q are the same transform;
// nothing in this class depends on the sign. There is no operator==: use IsApprox.
class RigidTransform {
 public:
  // Tolerance on |r| − 1 accepted (and corrected) by the checked factories: quaternions
  // printed with 4 decimals (e.g. 0.7071) are off by ~2e-5, while a real mistake (an unset
  // field, a wrong scale, an angle passed as a component) is off by far more.
  static constexpr double kUnitNormTolerance = 1e-3;
  // Tolerance on r·d, relative to 1 + |d| (|d| = |t|/2): round-off of a valid 1e6 m pose is
  // ~1e-10 absolute, far below this; a dual part with a real scalar error is rejected.
  static constexpr double kOrthogonalityTolerance = 1e-6;
  // Max |RᵀR − I| entry and |last row − [0 0 0 1]| accepted from a matrix.
  static constexpr double kOrthonormalityTolerance = 1e-6;

  // The identity transform.
  static RigidTransform Identity() { return RigidTransform(DualQuaternion::Identity()); }

  // p ↦ R(rotation) p + translation; Q = r + ε½ t r. `rotation` is normalised (precondition:
  // finite and non-zero; callers validate first, or use FromRotationTranslationChecked).
  static RigidTransform FromRotationTranslation(const Quaternion& rotation,
                                                const Vector3& translation) {
    return FromUnitRotationTranslation(rotation.Normalized(), translation);
  }
  // Same, but `rotation` must be unit already (not checked, not normalised).
  static RigidTransform FromUnitRotationTranslation(const Quaternion& r, const Vector3& t) {
    // ½ t r with t pure: ½(−t·u, w t + t × u).
    const Vector3 u = r.vec();
    const Vector3 dv = (t * r.w() + t.Cross(u)) * 0.5;
    return RigidTransform(DualQuaternion(r, Quaternion(-0.5 * t.Dot(u), dv)));
  }
  static RigidTransform FromRotation(const Quaternion& rotation) {
    return FromRotationTranslation(rotation, Vector3());
  }
  static RigidTransform FromTranslation(const Vector3& translation) {
    return FromUnitRotationTranslation(Quaternion::Identity(), translation);
  }
  // Validating variant: InvalidArgument for NaN/Inf components or |rotation| outside
  // 1 ± kUnitNormTolerance; otherwise the rotation is normalised.
  static absl::StatusOr<RigidTransform> FromRotationTranslationChecked(const Quaternion& rotation,
                                                                       const Vector3& translation);
  // The seed's other convention, translation first, then rotation: p ↦ R (p + t),
  // Q = r + ε½ r t. The result is the same transform as FromRotationTranslation(r, R t).
  static RigidTransform FromTranslationThenRotation(const Vector3& translation,
                                                    const Quaternion& rotation);
  // From raw dual-quaternion components. InvalidArgument for NaN/Inf, |r| outside
  // 1 ± kUnitNormTolerance (including r = 0), or |r·d| > kOrthogonalityTolerance·(1 + |d|).
  // Within those tolerances it is re-normalised exactly (see Normalized()).
  static absl::StatusOr<RigidTransform> FromDualQuaternion(const DualQuaternion& q);
  // The same checks, but the components are kept as given (no re-normalisation): for a value
  // the tree stored (unit already), so that a copy of the tree computes the same bits.
  static absl::StatusOr<RigidTransform> FromStoredDualQuaternion(const DualQuaternion& q);
  // From [R | t] (row-major). InvalidArgument unless finite, R orthonormal to
  // kOrthonormalityTolerance with det R > 0 (and, for 4x4, last row [0 0 0 1]).
  static absl::StatusOr<RigidTransform> FromMatrix34(const Matrix34& m);
  static absl::StatusOr<RigidTransform> FromMatrix4(const Matrix4& m);
  // From screw parameters (axis unit, moment ⊥ axis, both within 1e-6; angle, distance
  // finite; pitch is ignored). InvalidArgument otherwise.
  static absl::StatusOr<RigidTransform> FromScrew(const ScrewParameters& screw);
  // exp of a twist (precondition: finite). Taylor branches near angle 0.
  static RigidTransform Exp(const Twist& twist);

  // X_AC = X_AB * X_BC: apply X_BC first, then X_AB. As dual quaternions Q_AC = Q_AB Q_BC.
  RigidTransform operator*(const RigidTransform& X_BC) const {
    return RigidTransform(q_ * X_BC.q_);
  }
  RigidTransform& operator*=(const RigidTransform& X_BC) {
    q_ = q_ * X_BC.q_;
    return *this;
  }
  // p_A = X_AB * p_B: the point action Q V Q_ε† = 1 + ε(r v r† + t) with t = 2 d r†. Expanding
  // r v r† = v + 2w(u×v) + 2u×(u×v) and vec(d r†) = w d_v − d_w u + u×d_v (r = w + u,
  // d = d_w + d_v) gives p_A = v + 2(w c + u×c − d_w u) with c = u×v + d_v.
  Vector3 operator*(const Vector3& p_B) const {
    const Quaternion& r = q_.real();
    const Quaternion& d = q_.dual();
    const Vector3 u = r.vec();
    const Vector3 c = u.Cross(p_B) + d.vec();
    const Vector3 u2 = u + u;
    return p_B + c * (r.w() + r.w()) + u2.Cross(c) - u2 * d.w();
  }
  // The same as operator*(p_B), named.
  Vector3 TransformPoint(const Vector3& p_B) const { return *this * p_B; }
  // Rotates a direction (free vector): R v, no translation.
  Vector3 RotateVector(const Vector3& v_B) const { return q_.real().Rotate(v_B); }
  // p_A[i] = X_AB * p_B[i] for all i, converting once to a 3x4 matrix. InvalidArgument if
  // the sizes differ. `points_B` and `points_A` may be the same span.
  absl::Status TransformPoints(absl::Span<const Vector3> points_B,
                               absl::Span<Vector3> points_A) const;

  // X_BA = X_AB⁻¹ = Q†.
  RigidTransform Inverse() const { return RigidTransform(q_.QuaternionConjugate()); }

  // The unit rotation quaternion r (sign as stored).
  Quaternion rotation() const { return q_.real(); }
  // t = 2 d r†.
  Vector3 translation() const { return kernels::Translation(q_); }
  const DualQuaternion& dual_quaternion() const { return q_; }
  Matrix3 RotationMatrix() const { return q_.real().ToRotationMatrix(); }
  Matrix34 ToMatrix34() const;
  Matrix4 ToMatrix4() const;

  // Screw parameters of the motion (shortest: angle in [0, π]).
  ScrewParameters ToScrew() const;
  // Principal log (angle ≤ π): Exp(Log()) is this transform (up to sign).
  Twist Log() const;
  // X^τ = exp(τ log X): the fraction τ of the screw motion (any real τ).
  RigidTransform Power(double tau) const;

  // Screw linear interpolation on the shortest path, Q_a (Q_a† Q_b')^τ with Q_b' = ±Q_b so
  // that r_a·r_b' ≥ 0: a at τ = 0, b at τ = 1, constant screw speed.
  static RigidTransform ScLerp(const RigidTransform& a, const RigidTransform& b, double tau);
  // tf2-style: slerp of the rotations (shortest path), lerp of the translations.
  static RigidTransform SlerpLerp(const RigidTransform& a, const RigidTransform& b, double tau);

  // Re-establishes |r| = 1 and r·d = 0 exactly (to round-off): r ← r/|r|, d ← d/|r|,
  // d ← d − (r·d) r.
  RigidTransform Normalized() const;
  // The same transform with w ≥ 0 (if w = 0, the first non-zero of x, y, z positive).
  RigidTransform Canonicalized() const;

  // True iff the rotation angle between the two is ≤ rot_tol_rad and the translations are
  // within trans_tol_m (Euclidean). Insensitive to the sign of either dual quaternion.
  bool IsApprox(const RigidTransform& other, double rot_tol_rad, double trans_tol_m) const;
  // Rotation angle in [0, π] of this⁻¹ * other (atan2-based).
  double RotationAngleTo(const RigidTransform& other) const;
  // |t_other − t_this| in metres.
  double TranslationDistanceTo(const RigidTransform& other) const;

 private:
  explicit RigidTransform(const DualQuaternion& q) : q_(q) {}
  DualQuaternion q_;
};

}  // namespace frametree

#endif  // FRAMETREE_CORE_RIGID_TRANSFORM_H_
