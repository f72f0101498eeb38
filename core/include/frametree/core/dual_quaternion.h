// General dual quaternions Q = r + εd (not necessarily unit).
#ifndef FRAMETREE_CORE_DUAL_QUATERNION_H_
#define FRAMETREE_CORE_DUAL_QUATERNION_H_

#include <type_traits>

#include "absl/status/statusor.h"
#include "frametree/core/dual_number.h"
#include "frametree/core/quaternion.h"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace frametree {

class DualQuaternion;

namespace internal {
// Q₁Q₂ with SSE2 (two doubles per register): the hot path of RigidTransform composition.
// Defined below. It equals ScalarProduct() up to the order in which the sums are rounded
// (both are accurate to a few ulps).
DualQuaternion DualQuaternionProduct(const DualQuaternion& a, const DualQuaternion& b);
}  // namespace internal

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
  // Q₁Q₂ = r₁r₂ + ε(r₁d₂ + d₁r₂).
  constexpr DualQuaternion operator*(const DualQuaternion& o) const {
    if (std::is_constant_evaluated()) return ScalarProduct(o);
    return internal::DualQuaternionProduct(*this, o);
  }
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

namespace internal {

#if defined(__SSE2__)
// Quaternions as two SSE2 registers [w, x], [y, z]. With the sign flips on the left operand,
// the Hamilton product a b is
//   [w, x] = a_w [b_w, b_x] + [−a_x, a_x] [b_x, b_w] + [−a_y, a_y] [b_y, b_z] − a_z [b_z, b_y]
//   [y, z] = a_w [b_y, b_z] + [−a_x, a_x] [b_z, b_y] − [−a_y, a_y] [b_w, b_x] + a_z [b_x, b_w]
struct SseRight {  // b: [w, x], [y, z] and the swapped [x, w], [z, y]
  __m128d l, h, ls, hs;
};
struct SseLeft {  // a: a_w, [−a_x, a_x], [−a_y, a_y], a_z
  __m128d w, x, y, z;
};

inline SseRight PrepareRight(const Quaternion& q) {
  SseRight r;
  r.l = _mm_set_pd(q.x(), q.w());
  r.h = _mm_set_pd(q.z(), q.y());
  r.ls = _mm_shuffle_pd(r.l, r.l, 1);
  r.hs = _mm_shuffle_pd(r.h, r.h, 1);
  return r;
}

inline SseLeft PrepareLeft(const Quaternion& q) {
  const __m128d neg_lo = _mm_set_pd(0.0, -0.0);  // flips the sign of lane 0
  return {_mm_set1_pd(q.w()), _mm_xor_pd(_mm_set1_pd(q.x()), neg_lo),
          _mm_xor_pd(_mm_set1_pd(q.y()), neg_lo), _mm_set1_pd(q.z())};
}

// Adds a b to (wx, yz).
inline void SseProductAccumulate(const SseLeft& a, const SseRight& b, __m128d& wx, __m128d& yz) {
  wx = _mm_add_pd(wx, _mm_sub_pd(_mm_add_pd(_mm_mul_pd(a.w, b.l), _mm_mul_pd(a.x, b.ls)),
                                 _mm_sub_pd(_mm_mul_pd(a.z, b.hs), _mm_mul_pd(a.y, b.h))));
  yz = _mm_add_pd(yz, _mm_add_pd(_mm_add_pd(_mm_mul_pd(a.w, b.h), _mm_mul_pd(a.x, b.hs)),
                                 _mm_sub_pd(_mm_mul_pd(a.z, b.ls), _mm_mul_pd(a.y, b.l))));
}

inline Quaternion ToQuaternion(__m128d wx, __m128d yz) {
  alignas(16) double v[4];
  _mm_store_pd(v, wx);
  _mm_store_pd(v + 2, yz);
  return Quaternion(v[0], v[1], v[2], v[3]);
}

inline DualQuaternion DualQuaternionProduct(const DualQuaternion& p, const DualQuaternion& q) {
  const SseRight qr = PrepareRight(q.real());
  __m128d real_wx = _mm_setzero_pd(), real_yz = _mm_setzero_pd();
  __m128d dual_wx = _mm_setzero_pd(), dual_yz = _mm_setzero_pd();
  {
    const SseLeft pr = PrepareLeft(p.real());
    SseProductAccumulate(pr, qr, real_wx, real_yz);
    SseProductAccumulate(pr, PrepareRight(q.dual()), dual_wx, dual_yz);
  }
  SseProductAccumulate(PrepareLeft(p.dual()), qr, dual_wx, dual_yz);
  return DualQuaternion(ToQuaternion(real_wx, real_yz), ToQuaternion(dual_wx, dual_yz));
}
#else
inline DualQuaternion DualQuaternionProduct(const DualQuaternion& p, const DualQuaternion& q) {
  return p.ScalarProduct(q);
}
#endif

}  // namespace internal

}  // namespace frametree

#endif  // FRAMETREE_CORE_DUAL_QUATERNION_H_
