#include "frametree/core/dual_quaternion.h"

#include "absl/status/status.h"

namespace frametree {

absl::StatusOr<DualNumber> DualQuaternion::Norm() const { return SquaredNorm().Sqrt(); }

absl::StatusOr<DualQuaternion> DualQuaternion::Inverse() const {
  const double n2 = real_.SquaredNorm();
  if (!(n2 > 0) || !IsFinite()) {
    return absl::InvalidArgumentError("dual quaternion with zero or non-finite real part");
  }
  const Quaternion r_inv = real_.Conjugate() * (1.0 / n2);
  return DualQuaternion(r_inv, -(r_inv * dual_ * r_inv));
}

}  // namespace frametree
