// frametree-vectors FILE.json...: evaluates every case of the test-vector files with the core,
// prints one line per failing case and ends with "N passed, M failed". Exit status 0 only if
// every case passed (an unknown case kind counts as a failure).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <string>

#include "absl/strings/str_cat.h"
#include "case_common.h"
#include "frametree/core/rigid_transform.h"
#include "nlohmann/json.hpp"
#include "tree_cases.h"

namespace frametree::conformance {
namespace {

using json = nlohmann::json;

CaseOutcome Fail(std::string detail) { return CaseOutcome{false, std::move(detail)}; }

// Reads input pose `key` or reports why it is invalid.
absl::StatusOr<RigidTransform> InputPose(const json& input, const char* key) {
  absl::StatusOr<RigidTransform> X = PoseFromJson(input.at(key));
  if (!X.ok())
    return absl::InvalidArgumentError(absl::StrCat("input ", key, ": ", X.status().message()));
  return X;
}

#define CONFORMANCE_ASSIGN_POSE(var, input, key)                   \
  absl::StatusOr<RigidTransform> var##_or = InputPose(input, key); \
  if (!var##_or.ok()) return Fail(var##_or.status().ToString());   \
  const RigidTransform var = *var##_or

CaseOutcome EvaluateCompose(const json& c, const Tolerance& tol) {
  CONFORMANCE_ASSIGN_POSE(X_a, c.at("input"), "a");
  CONFORMANCE_ASSIGN_POSE(X_b, c.at("input"), "b");
  if (auto err = ComparePose(X_a * X_b, c.at("expected").at("c"), tol)) return Fail(*err);
  // Sanity check of the vectors' README: a ∘ a⁻¹ is the identity (within the case's tolerance,
  // scaled by |t_a|).
  const RigidTransform I = X_a * X_a.Inverse();
  const double t_bound = tol.trans_abs + tol.trans_rel * X_a.translation().Norm();
  if (!I.IsApprox(RigidTransform::Identity(), tol.rot_rad, t_bound)) {
    return Fail("compose(a, inverse(a)) is not the identity");
  }
  return {true, ""};
}

CaseOutcome EvaluateInverse(const json& c, const Tolerance& tol) {
  CONFORMANCE_ASSIGN_POSE(X_a, c.at("input"), "a");
  if (auto err = ComparePose(X_a.Inverse(), c.at("expected").at("inv"), tol)) return Fail(*err);
  return {true, ""};
}

CaseOutcome EvaluateApply(const json& c, const Tolerance& tol) {
  CONFORMANCE_ASSIGN_POSE(X_a, c.at("input"), "a");
  const json& points = c.at("input").at("points");
  const json& expected = c.at("expected").at("points");
  if (points.size() != expected.size()) return Fail("points and expected differ in number");
  for (size_t i = 0; i < points.size(); ++i) {
    const Vector3 p = X_a * Vector3FromJson(points[i]);
    if (auto err = ComparePoint(p, expected[i], tol, tol.point_scale)) {
      return Fail(absl::StrCat("point ", i, ": ", *err));
    }
  }
  return {true, ""};
}

CaseOutcome EvaluateScLerp(const json& c, const Tolerance& tol) {
  CONFORMANCE_ASSIGN_POSE(X_a, c.at("input"), "a");
  CONFORMANCE_ASSIGN_POSE(X_b, c.at("input"), "b");
  const json& taus = c.at("input").at("taus");
  const json& poses = c.at("expected").at("poses");
  if (taus.size() != poses.size()) return Fail("taus and poses differ in number");
  for (size_t i = 0; i < taus.size(); ++i) {
    const double tau = taus[i].get<double>();
    if (auto err = ComparePose(RigidTransform::ScLerp(X_a, X_b, tau), poses[i], tol)) {
      return Fail(absl::StrCat("tau ", tau, ": ", *err));
    }
  }
  // Sanity check of the vectors' README: the end points are a and b themselves.
  if (!RigidTransform::ScLerp(X_a, X_b, 0).IsApprox(X_a, tol.rot_rad, tol.trans_abs) ||
      !RigidTransform::ScLerp(X_a, X_b, 1).IsApprox(X_b, tol.rot_rad, tol.trans_abs)) {
    return Fail("sclerp at tau = 0 or 1 does not return a or b");
  }
  if (c.at("expected").contains("relative_angle_rad")) {
    const double expected = c.at("expected").at("relative_angle_rad").get<double>();
    const double got = X_a.RotationAngleTo(X_b);
    if (!(std::abs(got - expected) <= tol.rot_rad)) {
      return Fail(absl::StrCat("relative angle ", got, " rad, expected ", expected));
    }
  }
  return {true, ""};
}

CaseOutcome EvaluateChain(const json& c, const Tolerance& tol) {
  const json& poses = c.at("input").at("poses");
  const json& prefix = c.at("expected").at("prefix");
  RigidTransform P = RigidTransform::Identity();
  size_t checked = 0;
  for (size_t k = 1; k <= poses.size(); ++k) {
    absl::StatusOr<RigidTransform> X = PoseFromJson(poses[k - 1]);
    if (!X.ok()) return Fail(absl::StrCat("pose ", k, ": ", X.status().ToString()));
    P = P * *X;
    const std::string key = std::to_string(k);
    if (prefix.contains(key)) {
      ++checked;
      if (auto err = ComparePose(P, prefix.at(key), tol)) {
        return Fail(absl::StrCat("prefix ", key, ": ", *err));
      }
    }
  }
  if (checked != prefix.size()) return Fail("a prefix length exceeds the chain");
  return {true, ""};
}

CaseOutcome Evaluate(const json& c) {
  const std::string kind = c.at("kind").get<std::string>();
  if (IsTreeKind(kind)) return EvaluateTreeCase(c);
  const Tolerance tol = ToleranceFromJson(c.at("tol"));
  if (kind == "compose") return EvaluateCompose(c, tol);
  if (kind == "inverse") return EvaluateInverse(c, tol);
  if (kind == "apply") return EvaluateApply(c, tol);
  if (kind == "sclerp") return EvaluateScLerp(c, tol);
  if (kind == "chain") return EvaluateChain(c, tol);
  return Fail(absl::StrCat("unknown case kind '", kind, "'"));
}

// nlohmann::json reports malformed or missing fields by throwing; this is the one place the
// runner turns that into a failed case (the core itself never throws).
CaseOutcome EvaluateGuarded(const json& c) {
  try {
    return Evaluate(c);
  } catch (const json::exception& e) {
    return Fail(absl::StrCat("malformed case: ", e.what()));
  }
}

int Run(int argc, char** argv) {
  // --margins: also print, per case kind, the largest fraction of a tolerance used.
  bool margins = false;
  int first = 1;
  if (argc > 1 && std::string(argv[1]) == "--margins") {
    margins = true;
    first = 2;
  }
  if (argc <= first) {
    std::fprintf(stderr, "usage: %s [--margins] FILE.json...\n", argv[0]);
    return 2;
  }
  std::map<std::string, double> worst_by_kind;
  int passed = 0, failed = 0;
  for (int i = first; i < argc; ++i) {
    std::ifstream in(argv[i]);
    if (!in) {
      std::printf("%s: cannot open\n", argv[i]);
      ++failed;
      continue;
    }
    const json doc = json::parse(in, nullptr, /*allow_exceptions=*/false);
    if (doc.is_discarded() || !doc.is_object() || !doc.contains("cases") ||
        !doc["cases"].is_array()) {
      std::printf("%s: not a vectors file (invalid JSON or no \"cases\" array)\n", argv[i]);
      ++failed;
      continue;
    }
    for (const json& c : doc["cases"]) {
      ResetWorstToleranceFraction();
      const CaseOutcome outcome = EvaluateGuarded(c);
      if (c.is_object() && c.contains("kind") && c["kind"].is_string()) {
        double& worst = worst_by_kind[c["kind"].get<std::string>()];
        worst = std::max(worst, WorstToleranceFraction());
      }
      if (outcome.passed) {
        ++passed;
      } else {
        ++failed;
        const std::string id = c.is_object() && c.contains("id") && c["id"].is_string()
                                   ? c["id"].get<std::string>()
                                   : "<no id>";
        std::printf("FAIL %s %s: %s\n", argv[i], id.c_str(), outcome.detail.c_str());
      }
    }
  }
  if (margins) {
    for (const auto& [kind, worst] : worst_by_kind) {
      std::printf("margin %s: worst %.1f%% of a tolerance\n", kind.c_str(), 100 * worst);
    }
  }
  std::printf("%d passed, %d failed\n", passed, failed);
  return failed == 0 && passed > 0 ? 0 : 1;
}

}  // namespace
}  // namespace frametree::conformance

int main(int argc, char** argv) { return frametree::conformance::Run(argc, argv); }
