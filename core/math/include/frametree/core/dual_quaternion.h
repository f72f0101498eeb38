// General dual quaternions Q = r + εd (not necessarily unit).
#ifndef FRAMETREE_CORE_DUAL_QUATERNION_H_
#define FRAMETREE_CORE_DUAL_QUATERNION_H_

#include <type_traits>

#include "absl/status/statusor.h"
#include "frametree/core/dq_kernels.h"
#include "frametree/core/dual_number.h"
#include "frametree/core/quaternion.h"

namespace frametree {

// A dual quaternion r + εd with real part r and dual part d (both quaternions), ε² = 0.
// This is the general algebra; rigid transforms use RigidTransform, which keeps the unit
// invariant |r| = 1, r·d = 0.
class DualQuaternion {
 public:
  // Zero real and dual parts would not be useful; the default is the identity 1 + ε0.
  constexpr DualQuaternion() = default;
  constexpr DualQuaternion(const Quaternion& real, const Quaternion& dual)
      : real_(real), dual_(dual) {}

  static constexpr DualQuaternion Identity() {
    return DualQuaternion(Quaternion::Identity(), Quaternion(0, 0, 0, 0));
  }

  constexpr const Quaternion& real() const { return real_; }
  constexpr const Quaternion& dual() const { return dual_; }

  constexpr DualQuaternion operator+(const DualQuaternion& o) const {
    return {real_ + o.real_, dual_ + o.dual_};
  }
  constexpr DualQuaternion operator-(const DualQuaternion& o) const {
    return {real_ - o.real_, dual_ - o.dual_};
  }
  constexpr DualQuaternion operator-() const { return {-real_, -dual_}; }
  constexpr DualQuaternion operator*(double s) const { return {real_ * s, dual_ * s}; }
  // Scalar product by a dual number (a + εb)(r + εd) = ar + ε(ad + br).
  constexpr DualQuaternion operator*(const DualNumber& s) const {
    return {real_ * s.real(), dual_ * s.real() + real_ * s.dual()};
  }
  // Q₁Q₂ = r₁r₂ + ε(r₁d₂ + d₁r₂) (kernels::DualProduct).
  constexpr DualQuaternion operator*(const DualQuaternion& o) const {
    if (std::is_constant_evaluated()) return kernels::DualProduct(*this, o);
    return kernels::FastDualProduct(*this, o);
  }
  // The same product as operator*, spelled out as three quaternion products (equal bits).
  constexpr DualQuaternion ScalarProduct(const DualQuaternion& o) const {
    return {real_ * o.real_, real_ * o.dual_ + dual_ * o.real_};
  }

  // Q† = r† + εd†. Reverses products: (Q₁Q₂)† = Q₂†Q₁†. For a unit Q it is the inverse.
  constexpr DualQuaternion QuaternionConjugate() const {
    return {real_.Conjugate(), dual_.Conjugate()};
  }
  // Q_ε = r − εd. Does NOT reverse products: (Q₁Q₂)_ε = Q₁_ε Q₂_ε.
  constexpr DualQuaternion DualConjugate() const { return {real_, -dual_}; }
  // Q_ε† = r† − εd†. Reverses products. Q V Q_ε† applies a transform to a point V = 1 + εv.
  constexpr DualQuaternion CombinedConjugate() const {
    return {real_.Conjugate(), -dual_.Conjugate()};
  }

  // Q Q† = |r|² + ε 2(r·d), a dual number (the vector parts cancel).
  constexpr DualNumber SquaredNorm() const {
    return DualNumber(real_.SquaredNorm(), 2.0 * real_.Dot(dual_));
  }
  // ‖Q‖ = √(Q Q†) = |r| + ε (r·d)/|r|. For a unit dual quaternion it is 1 + ε0.
  // InvalidArgument if r = 0.
  absl::StatusOr<DualNumber> Norm() const;
  // Q⁻¹ = r⁻¹ − ε r⁻¹ d r⁻¹, so that Q Q⁻¹ = Q⁻¹ Q = 1. InvalidArgument if |r| = 0.
  absl::StatusOr<DualQuaternion> Inverse() const;

  bool IsFinite() const { return real_.IsFinite() && dual_.IsFinite(); }

 private:
  Quaternion real_;
  Quaternion dual_ = Quaternion(0, 0, 0, 0);
};

constexpr DualQuaternion operator*(double s, const DualQuaternion& q) { return q * s; }

}  // namespace frametree

#endif  // FRAMETREE_CORE_DUAL_QUATERNION_H_
