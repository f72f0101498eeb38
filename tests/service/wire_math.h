// Reference math for service tests, independent of the core's dual-quaternion code: rotation
// matrices and 4x4 homogeneous transforms built from the wire's quaternion and translation.
#ifndef FRAMETREE_TESTS_SERVICE_WIRE_MATH_H_
#define FRAMETREE_TESTS_SERVICE_WIRE_MATH_H_

#include <array>
#include <cmath>

#include "frametree/v1/frametree.pb.h"
#include "gtest/gtest.h"

namespace frametree::testing {

// A homogeneous transform X_AB: p_A = R p_B + t, as m[row][col].
using Mat4 = std::array<std::array<double, 4>, 4>;

// The rotation matrix of the unit Hamilton quaternion (w, x, y, z), with the translation t.
inline Mat4 Homogeneous(double w, double x, double y, double z, double tx, double ty, double tz) {
  Mat4 m{};
  m[0] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y), tx};
  m[1] = {2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x), ty};
  m[2] = {2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y), tz};
  m[3] = {0, 0, 0, 1};
  return m;
}

inline Mat4 operator*(const Mat4& a, const Mat4& b) {
  Mat4 c{};
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) {
      for (int k = 0; k < 4; ++k) c[i][j] += a[i][k] * b[k][j];
    }
  }
  return c;
}

// The inverse of a rigid transform: [Rᵀ, −Rᵀ t].
inline Mat4 RigidInverse(const Mat4& m) {
  Mat4 r{};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) r[i][j] = m[j][i];
    r[i][3] = -(m[0][i] * m[0][3] + m[1][i] * m[1][3] + m[2][i] * m[2][3]);
  }
  r[3][3] = 1;
  return r;
}

inline Mat4 FromWire(const v1::Transform& X) {
  const v1::Quaternion& r = X.rotation();
  const v1::Vector3& t = X.translation();
  return Homogeneous(r.w(), r.x(), r.y(), r.z(), t.x(), t.y(), t.z());
}

// Hamilton product a b of quaternions given as {w, x, y, z}.
inline std::array<double, 4> QuatProduct(const std::array<double, 4>& a,
                                         const std::array<double, 4>& b) {
  return {a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
          a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
          a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
          a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]};
}

inline double MaxAbsDifference(const Mat4& a, const Mat4& b) {
  double worst = 0;
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) worst = std::max(worst, std::abs(a[i][j] - b[i][j]));
  }
  return worst;
}

}  // namespace frametree::testing

#endif  // FRAMETREE_TESTS_SERVICE_WIRE_MATH_H_
