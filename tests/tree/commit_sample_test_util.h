// Helpers shared by the CommitSample tests (commit_sample_test.cc, commit_sample_reuse_test.cc).
#ifndef FRAMETREE_TESTS_TREE_COMMIT_SAMPLE_TEST_UTIL_H_
#define FRAMETREE_TESTS_TREE_COMMIT_SAMPLE_TEST_UTIL_H_

#include <atomic>
#include <cstring>
#include <map>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "frametree/core/frame_tree.h"
#include "gtest/gtest.h"
#include "tree_test_util.h"

namespace frametree::testing {

inline constexpr TimeNs kMs = 1'000'000;

inline RigidTransform Pose(int i) {
  return RigidTransform::FromRotationTranslation(
      Quaternion::FromAxisAngle(Vector3(0, 0, 1), 0.01 * i), Vector3(i, 0.5 * i, 0));
}

// A dynamic frame with `n` samples at first, first + step, ...: its buffer then has room for
// about n / 4 more (a buffer grows by a quarter), so the next samples go in place.
inline PutFrame Seeded(std::string name, std::string parent, int n, TimeNs first, TimeNs step) {
  std::vector<std::pair<TimeNs, RigidTransform>> samples;
  for (int i = 0; i < n; ++i) samples.emplace_back(first + i * step, Pose(i));
  return Dynamic(std::move(name), std::move(parent), std::move(samples));
}

// Commits and fails the test on error; returns the new revision (-1 on error).
inline int64_t MustCommitSample(FrameTree& tree, PreparedSample& prepared, const PoseInput& pose) {
  absl::StatusOr<int64_t> r = tree.CommitSample(prepared, pose);
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? *r : -1;
}

}  // namespace frametree::testing

#endif  // FRAMETREE_TESTS_TREE_COMMIT_SAMPLE_TEST_UTIL_H_
