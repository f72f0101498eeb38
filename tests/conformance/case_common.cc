#include "case_common.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "frametree/core/quaternion.h"

namespace frametree::conformance {

Tolerance ToleranceFromJson(const nlohmann::json& tol) {
  Tolerance t;
  t.rot_rad = tol.at("rot_rad").get<double>();
  t.trans_abs = tol.at("trans_abs").get<double>();
  t.trans_rel = tol.at("trans_rel").get<double>();
  if (tol.contains("point_scale")) t.point_scale = tol.at("point_scale").get<double>();
  return t;
}

Vector3 Vector3FromJson(const nlohmann::json& v) {
  return Vector3(v.at(0).get<double>(), v.at(1).get<double>(), v.at(2).get<double>());
}

namespace {

Quaternion QuaternionFromJson(const nlohmann::json& q) {
  // Vector files use scipy order [x, y, z, w].
  return Quaternion(q.at(3).get<double>(), q.at(0).get<double>(), q.at(1).get<double>(),
                    q.at(2).get<double>());
}

std::string Format(const Quaternion& q) {
  return absl::StrFormat("[x=%.17g y=%.17g z=%.17g w=%.17g]", q.x(), q.y(), q.z(), q.w());
}
std::string Format(const Vector3& v) {
  return absl::StrFormat("[%.17g %.17g %.17g]", v.x, v.y, v.z);
}

double worst_fraction = 0;

void Record(double err, double tol) {
  if (tol > 0) worst_fraction = std::max(worst_fraction, err / tol);
}

}  // namespace

double WorstToleranceFraction() { return worst_fraction; }
void ResetWorstToleranceFraction() { worst_fraction = 0; }

absl::StatusOr<RigidTransform> PoseFromJson(const nlohmann::json& pose) {
  return RigidTransform::FromRotationTranslationChecked(QuaternionFromJson(pose.at("q")),
                                                        Vector3FromJson(pose.at("t")));
}

std::optional<std::string> ComparePose(const RigidTransform& got, const nlohmann::json& expected,
                                       const Tolerance& tol) {
  const Quaternion q_exp = QuaternionFromJson(expected.at("q"));
  const Vector3 t_exp = Vector3FromJson(expected.at("t"));
  const Quaternion q_got = got.rotation().Normalized();
  const double s = q_got.Dot(q_exp) < 0 ? -1.0 : 1.0;
  const double chord = (q_got - q_exp * s).Norm();
  const double angle = 2.0 * std::asin(std::min(1.0, chord / 2.0));
  const Vector3 t_got = got.translation();
  const double t_err = (t_got - t_exp).Norm();
  const double t_bound = tol.trans_abs + tol.trans_rel * t_exp.Norm();
  Record(angle, tol.rot_rad);
  Record(t_err, t_bound);
  if (angle <= tol.rot_rad && t_err <= t_bound) return std::nullopt;
  return absl::StrFormat(
      "rotation error %.3g rad (tol %.3g), translation error %.3g m (tol %.3g); got q=%s t=%s, "
      "expected q=%s t=%s",
      angle, tol.rot_rad, t_err, t_bound, Format(q_got), Format(t_got), Format(q_exp),
      Format(t_exp));
}

std::optional<std::string> ComparePoint(const Vector3& got, const nlohmann::json& expected,
                                        const Tolerance& tol, double scale) {
  const Vector3 p_exp = Vector3FromJson(expected);
  const double err = (got - p_exp).Norm();
  const double bound = tol.trans_abs + tol.trans_rel * scale;
  Record(err, bound);
  if (err <= bound) return std::nullopt;
  return absl::StrFormat("point error %.3g m (tol %.3g); got %s, expected %s", err, bound,
                         Format(got), Format(p_exp));
}

}  // namespace frametree::conformance
