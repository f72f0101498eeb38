// The value of one edge at a lookup time: a stored pose or the interpolation between two.
#ifndef FRAMETREE_TREE_INTERNAL_INTERPOLATION_H_
#define FRAMETREE_TREE_INTERNAL_INTERPOLATION_H_

#include <algorithm>
#include <cstdint>

#include "frametree/core/dq_kernels.h"
#include "frametree/core/dual_quaternion.h"
#include "frametree/core/frame_tree_types.h"
#include "frametree/core/rigid_transform.h"
#include "internal/frame_node.h"
#include "internal/history.h"

namespace frametree {
namespace tree_internal {

// (t - a) / (b - a) for a < t < b, exact differences (they may exceed int64 but not uint64).
inline double Fraction(TimeNs a, TimeNs t, TimeNs b) {
  const uint64_t num = static_cast<uint64_t>(t) - static_cast<uint64_t>(a);
  const uint64_t den = static_cast<uint64_t>(b) - static_cast<uint64_t>(a);
  return static_cast<double>(num) / static_cast<double>(den);
}

// X_PC of an edge at `time`, or false if it has no sample there (`h`: its samples at the
// snapshot's revision, for a dynamic edge).
inline bool EdgeValue(const FrameNode& node, const EdgeView& h, const LookupTime& time,
                      Interpolation interpolation, DualQuaternion* X_PC) {
  if (node.kind == FrameKind::kStatic) {
    *X_PC = node.static_X_PC().dual_quaternion();
    return true;
  }
  const uint32_t n = h.size();
  if (n == 0) return false;
  if (time.mode != LookupTime::Mode::kAt) {
    *X_PC = h.pose(n - 1).dual_quaternion();
    return true;
  }
  const TimeNs* stamps = h.stamps();
  const TimeNs t = time.time_ns;
  if (t < stamps[0] || t > stamps[n - 1]) return false;
  const uint32_t i = static_cast<uint32_t>(std::lower_bound(stamps, stamps + n, t) - stamps);
  if (stamps[i] == t) {
    *X_PC = h.pose(i).dual_quaternion();
    return true;
  }
  const double u = Fraction(stamps[i - 1], t, stamps[i]);
  const DualQuaternion& qa = h.pose(i - 1).dual_quaternion();
  const DualQuaternion& qb = h.pose(i).dual_quaternion();
  *X_PC = interpolation == Interpolation::kScLerp ? kernels::ScLerp(qa, qb, u)
                                                  : kernels::SlerpLerp(qa, qb, u);
  return true;
}

// X_TS = X_NT⁻¹ X_NS as a RigidTransform, re-normalised once at the end: the rotation is
// normalised and the dual part rebuilt from it and the translation (the composed product is
// unit to round-off, so this only removes the drift of long chains).
inline RigidTransform FinishPath(const DualQuaternion& X_NT, const DualQuaternion& X_NS) {
  const DualQuaternion X = kernels::DualProduct(X_NT.QuaternionConjugate(), X_NS);
  return RigidTransform::FromRotationTranslation(X.real(), kernels::Translation(X));
}

}  // namespace tree_internal
}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_INTERPOLATION_H_
