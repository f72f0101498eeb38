// Results that do not fit a double. Every input is finite, but a product of finite transforms
// need not be (two translations of 1.7e308 m add up to infinity): such a result is never sent
// as NaN or Inf; it is OUT_OF_RANGE, naming where the product overflowed.
#ifndef FRAMETREE_WIRE_OVERFLOW_H_
#define FRAMETREE_WIRE_OVERFLOW_H_

#include <cmath>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/rigid_transform.h"
#include "wire/run_lookup.h"

namespace frametree::wire {

// Both forms a reply carries: the dual part holds t/2, so a dual quaternion can be finite while
// its translation t is not. Every lookup checks this, so t = 2 d r† is computed only when d is
// near the edge: with |r| = 1 each component of t is at most 8 max|d_i|.
inline bool IsFinite(const RigidTransform& X) {
  const DualQuaternion& Q = X.dual_quaternion();
  if (!Q.IsFinite()) return false;
  constexpr double kFar = 1e306;  // 8 * kFar is far below the largest double, 1.8e308
  const Quaternion& d = Q.dual();
  if (std::abs(d.w()) < kFar && std::abs(d.x()) < kFar && std::abs(d.y()) < kFar &&
      std::abs(d.z()) < kFar) {
    return true;
  }
  const Vector3 t = X.translation();
  return std::isfinite(t.x) && std::isfinite(t.y) && std::isfinite(t.z);
}

// OUT_OF_RANGE for a lookup whose X_TS is not finite: names the edge (by its child frame) at
// which the product along the path first stopped being finite.
absl::Status LookupOverflow(const Snapshot& snapshot, const LookupSpec& spec);

// OUT_OF_RANGE for a computed value (`what`) of request field `field` that is not finite.
absl::Status ResultOverflow(absl::string_view field, absl::string_view what);

}  // namespace frametree::wire

#endif  // FRAMETREE_WIRE_OVERFLOW_H_
