// Bulk application of a transform to packed coordinates (x0, y0, z0, x1, y1, z1, ...), the
// layout of the wire's packed `repeated double` fields. The transform is converted once to a
// 3x4 matrix [R | t], then each point costs 9 multiplications and 9 additions.
#ifndef FRAMETREE_CORE_PACKED_POINTS_H_
#define FRAMETREE_CORE_PACKED_POINTS_H_

#include <cstddef>

#include "absl/types/span.h"
#include "frametree/core/rigid_transform.h"

namespace frametree {

// xyz_A[i] = X_AB * xyz_B[i] (points: rotate, then translate). Precondition: both spans have
// the same length, a multiple of 3; they may be the same memory.
inline void TransformPackedPoints(const RigidTransform& X_AB, absl::Span<const double> xyz_B,
                                  absl::Span<double> xyz_A) {
  const Matrix34 m = X_AB.ToMatrix34();
  const std::size_t n = xyz_B.size() / 3;
  for (std::size_t i = 0; i < n; ++i) {
    const double x = xyz_B[3 * i], y = xyz_B[3 * i + 1], z = xyz_B[3 * i + 2];
    xyz_A[3 * i] = m[0][0] * x + m[0][1] * y + m[0][2] * z + m[0][3];
    xyz_A[3 * i + 1] = m[1][0] * x + m[1][1] * y + m[1][2] * z + m[1][3];
    xyz_A[3 * i + 2] = m[2][0] * x + m[2][1] * y + m[2][2] * z + m[2][3];
  }
}

// v_A[i] = R_AB v_B[i] (free vectors: rotate only). Same preconditions.
inline void RotatePackedVectors(const RigidTransform& X_AB, absl::Span<const double> v_B,
                                absl::Span<double> v_A) {
  const Matrix34 m = X_AB.ToMatrix34();
  const std::size_t n = v_B.size() / 3;
  for (std::size_t i = 0; i < n; ++i) {
    const double x = v_B[3 * i], y = v_B[3 * i + 1], z = v_B[3 * i + 2];
    v_A[3 * i] = m[0][0] * x + m[0][1] * y + m[0][2] * z;
    v_A[3 * i + 1] = m[1][0] * x + m[1][1] * y + m[1][2] * z;
    v_A[3 * i + 2] = m[2][0] * x + m[2][1] * y + m[2][2] * z;
  }
}

}  // namespace frametree

#endif  // FRAMETREE_CORE_PACKED_POINTS_H_
