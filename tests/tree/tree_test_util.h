// Small helpers shared by the frame-tree tests.
#ifndef FRAMETREE_TESTS_TREE_TREE_TEST_UTIL_H_
#define FRAMETREE_TESTS_TREE_TREE_TEST_UTIL_H_

#include <cmath>
#include <cstddef>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/quaternion.h"
#include "frametree/core/rigid_transform.h"
#include "gtest/gtest.h"

namespace frametree::testing {

inline constexpr double kPi = 3.14159265358979323846;

inline RigidTransform Translation(double x, double y, double z) {
  return RigidTransform::FromTranslation(Vector3(x, y, z));
}
// Rotation by `angle` about +z (radians).
inline RigidTransform RotZ(double angle) {
  return RigidTransform::FromRotation(Quaternion::FromAxisAngle(Vector3::UnitZ(), angle));
}
inline RigidTransform RotZThenTranslate(double angle, double x, double y, double z) {
  return RigidTransform::FromRotationTranslation(Quaternion::FromAxisAngle(Vector3::UnitZ(), angle),
                                                 Vector3(x, y, z));
}

inline PutFrame Static(std::string name, std::string parent, RigidTransform X_PC) {
  PutFrame p;
  p.name = std::move(name);
  p.parent = std::move(parent);
  p.kind = FrameKind::kStatic;
  p.poses.push_back(PoseInput{std::nullopt, X_PC});
  return p;
}

inline PutFrame Dynamic(std::string name, std::string parent,
                        std::vector<std::pair<TimeNs, RigidTransform>> samples) {
  PutFrame p;
  p.name = std::move(name);
  p.parent = std::move(parent);
  p.kind = FrameKind::kDynamic;
  for (auto& [t, X] : samples) p.poses.push_back(PoseInput{t, X});
  return p;
}

template <typename... Ops>
WriteBatch Batch(Ops... ops) {
  WriteBatch b;
  b.authority = "test";
  (b.ops.push_back(FrameOp(std::move(ops))), ...);
  return b;
}

// Commits and fails the test on error; returns the new revision (-1 on error).
inline int64_t MustCommit(FrameTree& tree, WriteBatch batch) {
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> e = tree.Commit(std::move(batch));
  EXPECT_TRUE(e.ok()) << e.status();
  return e.ok() ? (*e)->revision : -1;
}

inline ::testing::AssertionResult HasCode(const absl::Status& status, absl::StatusCode code,
                                          const std::string& substring = "") {
  if (status.code() != code) {
    return ::testing::AssertionFailure()
           << "expected code " << absl::StatusCodeToString(code) << ", got " << status;
  }
  if (!substring.empty() && status.message().find(substring) == absl::string_view::npos) {
    return ::testing::AssertionFailure()
           << "message of " << status << " lacks \"" << substring << "\"";
  }
  return ::testing::AssertionSuccess();
}

// Round-off of a few compositions of unit-scale transforms is ~1e-15; 1e-12 leaves room.
inline constexpr double kTol = 1e-12;

inline ::testing::AssertionResult Near(const RigidTransform& got, const RigidTransform& want,
                                       double tol = kTol) {
  if (got.IsApprox(want, tol, tol)) return ::testing::AssertionSuccess();
  const Vector3 tg = got.translation(), tw = want.translation();
  return ::testing::AssertionFailure()
         << "got t=(" << tg.x << ", " << tg.y << ", " << tg.z << ") angle to want "
         << got.RotationAngleTo(want) << " rad; want t=(" << tw.x << ", " << tw.y << ", " << tw.z
         << ")";
}

inline ::testing::AssertionResult NearPoint(const Vector3& got, const Vector3& want,
                                            double tol = kTol) {
  if ((got - want).Norm() <= tol) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure()
         << "got (" << got.x << ", " << got.y << ", " << got.z << "), want (" << want.x << ", "
         << want.y << ", " << want.z << "), diff " << (got - want).Norm();
}

// A controllable clock for commit times.
struct FakeClock {
  TimeNs now = 1'000'000'000;
  std::function<TimeNs()> AsFunction() {
    return [this] { return now; };
  }
};

// Tree options whose clock is `clock`.
inline FrameTreeOptions WithClock(FakeClock& clock) {
  FrameTreeOptions o;
  o.clock = clock.AsFunction();
  return o;
}

// Bit for bit.
inline bool Same(const RigidTransform& a, const RigidTransform& b) {
  return std::memcmp(&a.dual_quaternion(), &b.dual_quaternion(), sizeof(DualQuaternion)) == 0;
}

// Two frame records alike, their samples bit for bit.
inline ::testing::AssertionResult SameRecord(const FrameRecord& a, const FrameRecord& b) {
  if (a.name != b.name || a.parent != b.parent || a.kind != b.kind ||
      a.modified_revision != b.modified_revision || a.last_arrival_ns != b.last_arrival_ns ||
      a.authority != b.authority || a.ttl_ns != b.ttl_ns ||
      a.history.window_ns != b.history.window_ns ||
      a.history.max_samples != b.history.max_samples || a.samples.size() != b.samples.size()) {
    return ::testing::AssertionFailure()
           << "records of '" << a.name << "' differ: modified " << a.modified_revision << " vs "
           << b.modified_revision << ", arrival " << a.last_arrival_ns << " vs "
           << b.last_arrival_ns << ", samples " << a.samples.size() << " vs " << b.samples.size()
           << ", authority '" << a.authority << "' vs '" << b.authority << "'";
  }
  for (std::size_t i = 0; i < a.samples.size(); ++i) {
    if (a.samples[i].stamp_ns != b.samples[i].stamp_ns ||
        !Same(a.samples[i].X_PC, b.samples[i].X_PC)) {
      return ::testing::AssertionFailure() << "sample " << i << " of '" << a.name << "' differs";
    }
  }
  return ::testing::AssertionSuccess();
}

}  // namespace frametree::testing

#endif  // FRAMETREE_TESTS_TREE_TREE_TEST_UTIL_H_
