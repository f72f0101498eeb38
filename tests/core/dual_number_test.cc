#include "frametree/core/dual_number.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace frametree {
namespace {

// Seed eq. 1: ε ≠ 0 but ε² = 0.
TEST(DualNumber, EpsilonSquaredIsZero) {
  const DualNumber eps(0, 1);
  EXPECT_NE(eps, DualNumber(0, 0));
  EXPECT_EQ(eps * eps, DualNumber(0, 0));
}

TEST(DualNumber, ArithmeticFollowsEpsilonSquaredZero) {
  const DualNumber a(2, 3), b(-5, 7);
  EXPECT_EQ(a + b, DualNumber(-3, 10));
  EXPECT_EQ(a - b, DualNumber(7, -4));
  // (2 + 3ε)(−5 + 7ε) = −10 + (14 − 15)ε; the 21ε² term vanishes.
  EXPECT_EQ(a * b, DualNumber(-10, -1));
  EXPECT_EQ(a * 2.0, DualNumber(4, 6));
  EXPECT_EQ(-a, DualNumber(-2, -3));
}

// Seed eqs. 2 and 3: s† = a − εb and s s† = a².
TEST(DualNumber, ConjugateProductIsRealSquare) {
  const DualNumber s(1.5, -4.25);
  EXPECT_EQ(s.Conjugate(), DualNumber(1.5, 4.25));
  EXPECT_EQ(s * s.Conjugate(), DualNumber(1.5 * 1.5, 0));
}

TEST(DualNumber, DivisionInvertsMultiplication) {
  const DualNumber a(3, 5), b(-2, 0.5);
  absl::StatusOr<DualNumber> q = (a * b).DividedBy(b);
  ASSERT_TRUE(q.ok()) << q.status();
  // Values are small integers and halves: the arithmetic is exact.
  EXPECT_EQ(*q, a);
}

TEST(DualNumber, DivisionByZeroRealPartIsAnError) {
  EXPECT_FALSE(DualNumber(1, 1).DividedBy(DualNumber(0, 1)).ok());
  EXPECT_FALSE(DualNumber(1, 1).DividedBy(DualNumber(0, 0)).ok());
}

TEST(DualNumber, SqrtSquaresBack) {
  const DualNumber s(6.25, 3);
  absl::StatusOr<DualNumber> root = s.Sqrt();
  ASSERT_TRUE(root.ok());
  // √(6.25 + 3ε) = 2.5 + (3/5)ε; one rounding in 3/5.
  EXPECT_DOUBLE_EQ(root->real(), 2.5);
  EXPECT_DOUBLE_EQ(root->dual(), 0.6);
  const DualNumber back = *root * *root;
  EXPECT_DOUBLE_EQ(back.real(), 6.25);
  EXPECT_DOUBLE_EQ(back.dual(), 3.0);
}

TEST(DualNumber, SqrtNeedsPositiveRealPart) {
  EXPECT_FALSE(DualNumber(0, 1).Sqrt().ok());
  EXPECT_FALSE(DualNumber(-1, 0).Sqrt().ok());
  EXPECT_FALSE(DualNumber(std::numeric_limits<double>::quiet_NaN(), 0).Sqrt().ok());
  EXPECT_FALSE(DualNumber(std::numeric_limits<double>::infinity(), 0).Sqrt().ok());
}

}  // namespace
}  // namespace frametree
