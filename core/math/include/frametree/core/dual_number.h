// Dual numbers s = a + εb with ε ≠ 0, ε² = 0.
#ifndef FRAMETREE_CORE_DUAL_NUMBER_H_
#define FRAMETREE_CORE_DUAL_NUMBER_H_

#include "absl/status/statusor.h"

namespace frametree {

// A dual number a + εb (real part a, dual part b). Used for the norm of a dual quaternion.
class DualNumber {
 public:
  constexpr DualNumber() = default;
  constexpr DualNumber(double real, double dual) : real_(real), dual_(dual) {}

  constexpr double real() const { return real_; }
  constexpr double dual() const { return dual_; }

  constexpr DualNumber operator+(const DualNumber& o) const {
    return {real_ + o.real_, dual_ + o.dual_};
  }
  constexpr DualNumber operator-(const DualNumber& o) const {
    return {real_ - o.real_, dual_ - o.dual_};
  }
  constexpr DualNumber operator-() const { return {-real_, -dual_}; }
  // (a₁ + εb₁)(a₂ + εb₂) = a₁a₂ + ε(a₁b₂ + b₁a₂), since ε² = 0.
  constexpr DualNumber operator*(const DualNumber& o) const {
    return {real_ * o.real_, real_ * o.dual_ + dual_ * o.real_};
  }
  constexpr DualNumber operator*(double s) const { return {real_ * s, dual_ * s}; }

  // s† = a − εb. Then s s† = a² (a real number).
  constexpr DualNumber Conjugate() const { return {real_, -dual_}; }

  // (a₁ + εb₁)/(a₂ + εb₂) = a₁/a₂ + ε(b₁a₂ − a₁b₂)/a₂². InvalidArgument if a₂ = 0 or the
  // result is not finite.
  absl::StatusOr<DualNumber> DividedBy(const DualNumber& o) const;
  // √(a + εb) = √a + ε b/(2√a). InvalidArgument unless a > 0 (finite).
  absl::StatusOr<DualNumber> Sqrt() const;

  constexpr bool operator==(const DualNumber& o) const = default;

 private:
  double real_ = 0;
  double dual_ = 0;
};

constexpr DualNumber operator*(double s, const DualNumber& d) { return d * s; }

}  // namespace frametree

#endif  // FRAMETREE_CORE_DUAL_NUMBER_H_
