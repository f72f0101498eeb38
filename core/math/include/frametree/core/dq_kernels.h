// The kernels every dual-quaternion product and interpolation goes through: the Hamilton
// product (a scalar form, and a 2-wide and a 4-wide vector form that round alike), the
// translation of a unit dual quaternion, slerp, ScLERP and slerp+lerp. Quaternion, DualQuaternion,
// RigidTransform and the frame tree's lookups all call these, so one formula gives one answer
// everywhere.
//
// The functions are templates over the quaternion and dual-quaternion types so that
// quaternion.h can use the product before DualQuaternion exists; they are instantiated only
// with frametree::Quaternion and frametree::DualQuaternion.
#ifndef FRAMETREE_CORE_DQ_KERNELS_H_
#define FRAMETREE_CORE_DQ_KERNELS_H_

#include <cmath>
#include <type_traits>
#include <utility>

#include "absl/base/attributes.h"

namespace frametree {
namespace kernels {

// The Hamilton product a b as a sum of four vectors, each a component of a times a signed
// permutation of b:
//   a b = a_w (b_w, b_x, b_y, b_z) + a_x (-b_x, b_w, -b_z, b_y)
//       + a_y (-b_y, b_z, b_w, -b_x) + a_z (-b_z, -b_y, b_x, b_w),
// summed as (first + second) + (third + fourth). VectorProduct below does exactly these
// operations in this order, so both forms give the same bits.
template <typename Quat>
ABSL_ATTRIBUTE_ALWAYS_INLINE constexpr Quat HamiltonProduct(const Quat& a, const Quat& b) {
  const double aw = a.w(), ax = a.x(), ay = a.y(), az = a.z();
  const double bw = b.w(), bx = b.x(), by = b.y(), bz = b.z();
  return Quat(
      (aw * bw + ax * -bx) + (ay * -by + az * -bz), (aw * bx + ax * bw) + (ay * bz + az * -by),
      (aw * by + ax * -bz) + (ay * bw + az * bx), (aw * bz + ax * by) + (ay * -bx + az * bw));
}

// p q = p_r q_r + ε (p_r q_d + p_d q_r).
template <typename DualQuat>
ABSL_ATTRIBUTE_ALWAYS_INLINE constexpr DualQuat DualProduct(const DualQuat& p, const DualQuat& q) {
  return DualQuat(HamiltonProduct(p.real(), q.real()),
                  HamiltonProduct(p.real(), q.dual()) + HamiltonProduct(p.dual(), q.real()));
}

#if defined(__GNUC__)
// The same product two lanes at a time, (w, x) and (y, z), for the baseline vector unit (SSE2,
// NEON): DualQuaternion::operator*. Lane for lane the operations of HamiltonProduct, in its
// order, so again the scalar form's bits.
namespace pair {

typedef double V2 __attribute__((vector_size(16)));
typedef double V2u __attribute__((vector_size(16), aligned(8), may_alias));

typedef long long V2i __attribute__((vector_size(16)));

// x with the sign of the lanes set in `mask` flipped (x * -1 there, exactly).
ABSL_ATTRIBUTE_ALWAYS_INLINE inline V2 FlipSigns(const V2& x, const V2i& mask) {
  return __builtin_bit_cast(V2, __builtin_bit_cast(V2i, x) ^ mask);
}

// a b for a = (alo, ahi), b = (blo, bhi), written to (*lo, *hi). The signs of the permutations
// are put on a's components instead (a_x (−b_x) = (−a_x) b_x exactly), once per a.
ABSL_ATTRIBUTE_ALWAYS_INLINE inline void HamiltonProduct(const V2& alo, const V2& ahi,
                                                         const V2& blo, const V2& bhi, V2* lo,
                                                         V2* hi) {
  constexpr long long kSign = -0x7fffffffffffffffLL - 1;
  const V2 aw = __builtin_shufflevector(alo, alo, 0, 0);
  const V2 ax = FlipSigns(__builtin_shufflevector(alo, alo, 1, 1), V2i{kSign, 0});
  const V2 ay = __builtin_shufflevector(ahi, ahi, 0, 0);
  const V2 az = __builtin_shufflevector(ahi, ahi, 1, 1);
  const V2 bls = __builtin_shufflevector(blo, blo, 1, 0);  // (b_x, b_w)
  const V2 bhs = __builtin_shufflevector(bhi, bhi, 1, 0);  // (b_z, b_y)
  *lo = (aw * blo + ax * bls) +
        (FlipSigns(ay, V2i{kSign, 0}) * bhi + FlipSigns(az, V2i{kSign, kSign}) * bhs);
  *hi = (aw * bhi + ax * bhs) + (FlipSigns(ay, V2i{0, kSign}) * blo + az * bls);
}

// kernels::DualProduct(p, q) for dual quaternions stored as eight doubles.
template <typename DualQuat>
ABSL_ATTRIBUTE_ALWAYS_INLINE inline DualQuat DualProduct(const DualQuat& p, const DualQuat& q) {
  static_assert(sizeof(DualQuat) == 8 * sizeof(double));
  using Quat = std::remove_cvref_t<decltype(p.real())>;
  // Unaligned loads (a dual quaternion is 8-byte aligned) into aligned registers.
  const V2u* pu = reinterpret_cast<const V2u*>(&p);
  const V2u* qu = reinterpret_cast<const V2u*>(&q);
  const V2 pr_lo = pu[0], pr_hi = pu[1], pd_lo = pu[2], pd_hi = pu[3];
  const V2 qr_lo = qu[0], qr_hi = qu[1], qd_lo = qu[2], qd_hi = qu[3];
  V2 rlo, rhi, dlo, dhi, elo, ehi;
  HamiltonProduct(pr_lo, pr_hi, qr_lo, qr_hi, &rlo, &rhi);
  HamiltonProduct(pr_lo, pr_hi, qd_lo, qd_hi, &dlo, &dhi);
  HamiltonProduct(pd_lo, pd_hi, qr_lo, qr_hi, &elo, &ehi);
  dlo += elo;
  dhi += ehi;
  return DualQuat(Quat(rlo[0], rlo[1], rhi[0], rhi[1]), Quat(dlo[0], dlo[1], dhi[0], dhi[1]));
}

}  // namespace pair
#endif

// DualProduct as DualQuaternion::operator* computes it: two lanes at a time where the compiler
// has vectors (the same bits).
template <typename DualQuat>
ABSL_ATTRIBUTE_ALWAYS_INLINE inline DualQuat FastDualProduct(const DualQuat& p, const DualQuat& q) {
#if defined(__GNUC__)
  return pair::DualProduct(p, q);
#else
  return DualProduct(p, q);
#endif
}

// Translation t = 2 vec(d r†) of a unit dual quaternion r + εd.
template <typename DualQuat>
ABSL_ATTRIBUTE_ALWAYS_INLINE inline auto Translation(const DualQuat& q) {
  const auto& r = q.real();
  const auto& d = q.dual();
  const auto u = r.vec();
  const auto dv = d.vec();
  return (dv * r.w() - u * d.w() + u.Cross(dv)) * 2.0;
}

// Whether -q, not q, has the canonical sign (w > 0, or w = 0 and the first non-zero of x, y, z
// positive). Quaternion::Canonicalized flips such a q; the interpolations flip such a relative
// rotation, so that they take the shorter path and Q_b and −Q_b give one curve.
template <typename Quat>
constexpr bool NeedsSignFlip(const Quat& r) {
  if (r.w() != 0) return r.w() < 0;
  if (r.x() != 0) return r.x() < 0;
  if (r.y() != 0) return r.y() < 0;
  return r.z() < 0;
}

// Screw linear interpolation on the shorter path, Q_a (Q_a† Q_b')^τ with Q_b' = ±Q_b chosen by
// NeedsSignFlip, through the dual-angle form Q = cos φ̂ + n̂ sin φ̂ (φ̂ = φ + ερ, n̂ = n + εm), for
// which Q^τ = cos τφ̂ + n̂ sin τφ̂: one atan2 and one sincos.
template <typename DualQuat>
ABSL_ATTRIBUTE_ALWAYS_INLINE inline DualQuat ScLerp(const DualQuat& a, const DualQuat& b,
                                                    double tau) {
  using Quat = std::remove_cvref_t<decltype(a.real())>;
  DualQuat rel = FastDualProduct(a.QuaternionConjugate(), b);
  if (NeedsSignFlip(rel.real())) rel = -rel;
  const Quat& r = rel.real();
  const Quat& d = rel.dual();
  const auto v = r.vec();
  const double s = v.Norm();  // sin φ
  if (s < 1e-100) {
    // No rotation (to far below round-off): a pure translation, Q^τ = 1 + ετ d to first
    // order in the (vanishing) angle.
    return FastDualProduct(a, DualQuat(Quat(1, v * tau), d * tau));
  }
  const double phi = std::atan2(s, r.w());
  const double inv_s = 1.0 / s;
  const auto n = v * inv_s;
  const double rho = -d.w() * inv_s;                     // half the pitch distance
  const auto m = (d.vec() - n * (rho * r.w())) * inv_s;  // moment part of the axis
  double sn, c;
  sincos(tau * phi, &sn, &c);
  const double trho = tau * rho;
  return FastDualProduct(a, DualQuat(Quat(c, n * sn), Quat(-trho * sn, n * (trho * c) + m * sn)));
}

// Slerp of unit quaternions on the shorter path: a (a† b')^τ with b' = ±b chosen by
// NeedsSignFlip.
template <typename Quat>
ABSL_ATTRIBUTE_ALWAYS_INLINE inline Quat Slerp(const Quat& a, const Quat& b, double tau) {
  Quat rel = HamiltonProduct(a.Conjugate(), b);
  if (NeedsSignFlip(rel)) rel = -rel;
  const auto v = rel.vec();
  const double s = v.Norm();
  if (s < 1e-100) return HamiltonProduct(a, Quat(1, v * tau));
  double sn, c;
  sincos(tau * std::atan2(s, rel.w()), &sn, &c);
  return HamiltonProduct(a, Quat(c, v * (sn / s)));
}

// tf2's curve: slerp of the rotations (shorter path), lerp of the translations.
template <typename DualQuat>
ABSL_ATTRIBUTE_ALWAYS_INLINE inline DualQuat SlerpLerp(const DualQuat& a, const DualQuat& b,
                                                       double tau) {
  using Quat = std::remove_cvref_t<decltype(a.real())>;
  const Quat r = Slerp(a.real(), b.real(), tau);
  const auto t = Translation(a) * (1.0 - tau) + Translation(b) * tau;
  // d = ½ t r, t pure: ½(−t·u, w t + t × u).
  const auto u = r.vec();
  return DualQuat(r, Quat(-0.5 * t.Dot(u), (t * r.w() + t.Cross(u)) * 0.5));
}

#if defined(__GNUC__)
// The vector form of the product on 4-double vectors (the vector extensions GCC and Clang
// share). Callers compile it for the vector unit they choose (the frame tree's path product
// uses target("avx2")). No vector is passed or returned by value (only in structs held in
// memory), so the calling convention does not depend on the vector unit.
namespace vec {

typedef double V4 __attribute__((vector_size(32)));
// An unaligned view of four doubles of a stored quaternion.
typedef double V4u __attribute__((vector_size(32), aligned(8), may_alias));

// A dual quaternion as two vectors: (w, x, y, z) of the real and of the dual part.
struct DualQuatV {
  V4 r, d;
};
// The four signed permutations of b in HamiltonProduct's sum.
struct Permuted {
  V4 p0, p1, p2, p3;
};

ABSL_ATTRIBUTE_ALWAYS_INLINE inline Permuted Permute(const V4& b) {
  return Permuted{b, __builtin_shufflevector(b, b, 1, 0, 3, 2) * V4{-1, 1, -1, 1},
                  __builtin_shufflevector(b, b, 2, 3, 0, 1) * V4{-1, 1, 1, -1},
                  __builtin_shufflevector(b, b, 3, 2, 1, 0) * V4{-1, -1, 1, 1}};
}
// HamiltonProduct(a, b) for b permuted once (DualProduct uses each twice), written to *out.
ABSL_ATTRIBUTE_ALWAYS_INLINE inline void VectorProduct(const V4& a, const Permuted& b, V4* out) {
  const V4 aw = __builtin_shufflevector(a, a, 0, 0, 0, 0);
  const V4 ax = __builtin_shufflevector(a, a, 1, 1, 1, 1);
  const V4 ay = __builtin_shufflevector(a, a, 2, 2, 2, 2);
  const V4 az = __builtin_shufflevector(a, a, 3, 3, 3, 3);
  *out = (aw * b.p0 + ax * b.p1) + (ay * b.p2 + az * b.p3);
}
// DualProduct(p, q).
ABSL_ATTRIBUTE_ALWAYS_INLINE inline DualQuatV DualProduct(const DualQuatV& p, const DualQuatV& q) {
  const Permuted qr = Permute(q.r);
  const Permuted qd = Permute(q.d);
  DualQuatV out;
  V4 dr;
  VectorProduct(p.r, qr, &out.r);
  VectorProduct(p.r, qd, &out.d);
  VectorProduct(p.d, qr, &dr);
  out.d += dr;
  return out;
}
// Loads a dual quaternion stored as eight doubles, real (w, x, y, z) then dual.
template <typename DualQuat>
ABSL_ATTRIBUTE_ALWAYS_INLINE inline DualQuatV Load(const DualQuat& q) {
  static_assert(sizeof(DualQuat) == 8 * sizeof(double));
  const V4u* p = reinterpret_cast<const V4u*>(&q);
  return DualQuatV{p[0], p[1]};
}
template <typename DualQuat>
ABSL_ATTRIBUTE_ALWAYS_INLINE inline DualQuat Store(const DualQuatV& v) {
  using Quat = std::remove_cvref_t<decltype(std::declval<DualQuat>().real())>;
  return DualQuat(Quat(v.r[0], v.r[1], v.r[2], v.r[3]), Quat(v.d[0], v.d[1], v.d[2], v.d[3]));
}

}  // namespace vec
#endif

}  // namespace kernels
}  // namespace frametree

#endif  // FRAMETREE_CORE_DQ_KERNELS_H_
