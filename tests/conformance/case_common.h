// Shared helpers of the conformance runner: JSON ↔ core conversions and the vectors' comparison
// rule (quaternions as [x, y, z, w], poses {q, t}).
#ifndef FRAMETREE_TESTS_CONFORMANCE_CASE_COMMON_H_
#define FRAMETREE_TESTS_CONFORMANCE_CASE_COMMON_H_

#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "frametree/core/rigid_transform.h"
#include "frametree/core/vector3.h"
#include "nlohmann/json.hpp"

namespace frametree::conformance {

// Outcome of one case: `detail` says what failed (empty when passed).
struct CaseOutcome {
  bool passed = false;
  std::string detail;
};

// The file's tolerances for one case.
struct Tolerance {
  double rot_rad = 0;
  double trans_abs = 0;
  double trans_rel = 0;
  double point_scale = 0;  // apply only
};

Tolerance ToleranceFromJson(const nlohmann::json& tol);
Vector3 Vector3FromJson(const nlohmann::json& v);
// {"q": [x, y, z, w], "t": [x, y, z]} → transform (validated, normalised on ingest).
absl::StatusOr<RigidTransform> PoseFromJson(const nlohmann::json& pose);

// The comparison rule of the vectors: nullopt if `got` matches `expected` (a POSE_OUT),
// otherwise a message with both values and the errors.
std::optional<std::string> ComparePose(const RigidTransform& got, const nlohmann::json& expected,
                                       const Tolerance& tol);
// |p_got − p_exp| ≤ trans_abs + trans_rel · scale.
std::optional<std::string> ComparePoint(const Vector3& got, const nlohmann::json& expected,
                                        const Tolerance& tol, double scale);

// Largest fraction of its tolerance used by any comparison since the last reset (for the
// runner's --margins report).
double WorstToleranceFraction();
void ResetWorstToleranceFraction();

}  // namespace frametree::conformance

#endif  // FRAMETREE_TESTS_CONFORMANCE_CASE_COMMON_H_
