#include "frametree/core/dual_number.h"

#include <cmath>

#include "absl/status/status.h"

namespace frametree {

absl::StatusOr<DualNumber> DualNumber::DividedBy(const DualNumber& o) const {
  if (o.real_ == 0 || !std::isfinite(o.real_)) {
    return absl::InvalidArgumentError("dual-number division needs a finite, non-zero real part");
  }
  const double a = real_ / o.real_;
  const double b = (dual_ * o.real_ - real_ * o.dual_) / (o.real_ * o.real_);
  if (!std::isfinite(a) || !std::isfinite(b)) {
    return absl::InvalidArgumentError("dual-number division overflowed");
  }
  return DualNumber(a, b);
}

absl::StatusOr<DualNumber> DualNumber::Sqrt() const {
  if (!(real_ > 0) || !std::isfinite(real_) || !std::isfinite(dual_)) {
    return absl::InvalidArgumentError("dual-number sqrt needs a finite, positive real part");
  }
  const double s = std::sqrt(real_);
  return DualNumber(s, dual_ / (2.0 * s));
}

}  // namespace frametree
