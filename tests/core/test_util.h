// Assertions and independent (Eigen-based) reference computations for the core tests.
#ifndef FRAMETREE_TESTS_CORE_TEST_UTIL_H_
#define FRAMETREE_TESTS_CORE_TEST_UTIL_H_

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "frametree/core/dual_quaternion.h"
#include "frametree/core/quaternion.h"
#include "frametree/core/rigid_transform.h"
#include "frametree/core/vector3.h"

namespace frametree::testing {

constexpr double kEps = 2.220446049250313e-16;  // DBL_EPSILON

inline std::string Str(const Vector3& v) {
  return absl::StrFormat("(%.17g, %.17g, %.17g)", v.x, v.y, v.z);
}
inline std::string Str(const Quaternion& q) {
  return absl::StrFormat("(w=%.17g, x=%.17g, y=%.17g, z=%.17g)", q.w(), q.x(), q.y(), q.z());
}
inline std::string Str(const DualQuaternion& q) {
  return "r=" + Str(q.real()) + " d=" + Str(q.dual());
}
inline std::string Str(const RigidTransform& X) {
  return "{q=" + Str(X.rotation()) + " t=" + Str(X.translation()) + "}";
}

// |a − b| ≤ tol (Euclidean), printing both and the difference.
inline ::testing::AssertionResult VectorNear(const Vector3& a, const Vector3& b, double tol) {
  const double err = (a - b).Norm();
  if (err <= tol) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure()
         << Str(a) << " vs " << Str(b) << ": |diff| = " << err << " > " << tol;
}

// Component-wise quaternion closeness (sign-sensitive: for the algebra, not rotations).
inline ::testing::AssertionResult QuaternionNear(const Quaternion& a, const Quaternion& b,
                                                 double tol) {
  const double err = (a - b).Norm();
  if (err <= tol) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure()
         << Str(a) << " vs " << Str(b) << ": |diff| = " << err << " > " << tol;
}

inline ::testing::AssertionResult DualQuaternionNear(const DualQuaternion& a,
                                                     const DualQuaternion& b, double tol) {
  const double err = std::max((a.real() - b.real()).Norm(), (a.dual() - b.dual()).Norm());
  if (err <= tol) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure()
         << Str(a) << " vs " << Str(b) << ": max part |diff| = " << err << " > " << tol;
}

// Same rigid transform (sign-insensitive) within rotation and translation tolerances.
inline ::testing::AssertionResult TransformNear(const RigidTransform& a, const RigidTransform& b,
                                                double rot_tol, double trans_tol) {
  const double angle = a.RotationAngleTo(b);
  const double dist = a.TranslationDistanceTo(b);
  if (angle <= rot_tol && dist <= trans_tol) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure()
         << Str(a) << " vs " << Str(b) << ": angle " << angle << " (tol " << rot_tol
         << "), distance " << dist << " (tol " << trans_tol << ")";
}

// Bit-identical dual quaternions (for results that must be exact, e.g. interpolation end
// points); `allow_negation` also accepts −b.
inline ::testing::AssertionResult SameDualQuaternion(const RigidTransform& a,
                                                     const RigidTransform& b,
                                                     bool allow_negation = false) {
  if (DualQuaternionNear(a.dual_quaternion(), b.dual_quaternion(), 0)) {
    return ::testing::AssertionSuccess();
  }
  if (allow_negation && DualQuaternionNear(a.dual_quaternion(), -b.dual_quaternion(), 0)) {
    return ::testing::AssertionSuccess();
  }
  return ::testing::AssertionFailure() << Str(a.dual_quaternion()) << " is not "
                                       << (allow_negation ? "±" : "") << Str(b.dual_quaternion());
}

// ---- Eigen as the independent reference ----
inline Eigen::Vector3d ToEigen(const Vector3& v) { return {v.x, v.y, v.z}; }
inline Vector3 FromEigen(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

// Isometry from raw (unnormalised allowed) rotation components and a translation.
inline Eigen::Isometry3d EigenIsometry(const Quaternion& q, const Vector3& t) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()).normalized().toRotationMatrix();
  X.translation() = ToEigen(t);
  return X;
}

// Compares a transform with an Eigen isometry: rotation angle of R_aᵀ R_b and translation.
inline ::testing::AssertionResult MatchesEigen(const RigidTransform& X, const Eigen::Isometry3d& E,
                                               double rot_tol, double trans_tol) {
  const Eigen::Quaterniond qe(E.linear());
  const Quaternion q(qe.w(), qe.x(), qe.y(), qe.z());
  const double angle = X.rotation().AngleTo(q);
  const double dist = (X.translation() - FromEigen(E.translation())).Norm();
  if (angle <= rot_tol && dist <= trans_tol) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure()
         << Str(X) << " vs Eigen q=" << Str(q) << " t=" << Str(FromEigen(E.translation()))
         << ": angle " << angle << " (tol " << rot_tol << "), distance " << dist << " (tol "
         << trans_tol << ")";
}

// ---- samples ----
struct RawPose {
  Quaternion q;  // Not necessarily unit, either sign.
  Vector3 t;
  std::string name;
};

inline Quaternion RandomUnitQuaternion(std::mt19937_64& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  return Quaternion(g(rng), g(rng), g(rng), g(rng)).Normalized();
}

inline Vector3 RandomVector(std::mt19937_64& rng, double scale) {
  std::uniform_real_distribution<double> u(-scale, scale);
  return Vector3(u(rng), u(rng), u(rng));
}

// The fixed hard samples (Sophus/manif style) followed by `n_random` seeded random ones.
inline std::vector<RawPose> Samples(int n_random, unsigned seed = 1234) {
  const double kPi = 3.14159265358979323846;
  const Vector3 axis = Vector3(1, 2, 3).Normalized();
  std::vector<RawPose> s = {
      {Quaternion::Identity(), Vector3(), "identity"},
      {Quaternion::FromAxisAngle(Vector3::UnitX(), 1e-9), Vector3(), "rot_1e-9"},
      {Quaternion::FromAxisAngle(axis, 1e-8), Vector3(1e-9, 0, 0), "rot_1e-8_trans_1e-9"},
      {Quaternion(0, 0, 0, 1), Vector3(1, 2, 3), "rot_pi_exact"},
      {Quaternion(0, axis), Vector3(-4, 0.5, 2), "rot_pi_oblique"},
      {Quaternion::FromAxisAngle(axis, kPi - 1e-6), Vector3(0.3, -0.2, 0.1), "rot_pi_minus"},
      {Quaternion::Identity(), Vector3(1e4, -2e4, 1e-9), "trans_1e4_beside_1e-9"},
      {Quaternion::FromAxisAngle(axis, 0.7), Vector3(1e6, -1e6, 5e5), "trans_1e6"},
      {-Quaternion::FromAxisAngle(axis, 0.7), Vector3(0.1, 0.2, 0.3), "negative_q"},
      {Quaternion::Identity(), Vector3(0, 0, 5), "pure_translation"},
      {Quaternion(0.5, 0.5, 0.5, 0.5) * (1 + 1e-6), Vector3(2, 0, 0), "unnormalised_input"},
  };
  std::mt19937_64 rng(seed);
  for (int i = 0; i < n_random; ++i) {
    s.push_back({RandomUnitQuaternion(rng), RandomVector(rng, 10.0), "random"});
  }
  return s;
}

inline RigidTransform ToTransform(const RawPose& p) {
  return RigidTransform::FromRotationTranslation(p.q, p.t);
}

}  // namespace frametree::testing

#endif  // FRAMETREE_TESTS_CORE_TEST_UTIL_H_
