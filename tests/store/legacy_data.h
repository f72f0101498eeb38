// What the legacy test data under tests/store/testdata holds (see its README): the frames a
// store written by the previous release must restore, checked field by field.
#ifndef FRAMETREE_TESTS_STORE_LEGACY_DATA_H_
#define FRAMETREE_TESTS_STORE_LEGACY_DATA_H_

#include <algorithm>
#include <string>
#include <vector>

#include "frametree/core/frame_tree.h"
#include "gtest/gtest.h"

namespace frametree::testing {

constexpr TimeNs kLegacyT0 = 1'700'000'000'000'000'000;

inline std::string LegacyDataPath(const std::string& name) {
  return std::string(FRAMETREE_STORE_TESTDATA) + "/" + name;
}

// One frame as the generator left it: its record and the 8 components of its newest sample's
// dual quaternion (real w x y z, dual w x y z), if it has one.
struct LegacyFrame {
  FrameRecord record;
  bool has_sample = false;
  TimeNs stamp_ns = 0;
  double dq[8] = {};
};

// The tree after the generator's last revision (7), sorted by name. `modified_revision` is
// checked for the SQLite file only (an etcd key's mod_revision stands for it).
inline std::vector<LegacyFrame> LegacyFrames() {
  auto frame = [](std::string name, std::string parent, FrameKind kind, std::string authority,
                  int64_t modified, TimeNs arrival) {
    LegacyFrame f;
    f.record.name = std::move(name);
    f.record.parent = std::move(parent);
    f.record.kind = kind;
    f.record.history = HistoryLimits{10'000'000'000, 1000};
    f.record.authority = std::move(authority);
    f.record.modified_revision = modified;
    f.record.last_arrival_ns = kLegacyT0 + arrival;
    return f;
  };
  std::vector<LegacyFrame> frames;
  LegacyFrame arm = frame("arm", "world", FrameKind::kDynamic, "robot-b", 7, 7000);
  arm.record.ttl_ns = 5'000'000'000;
  arm.record.history = HistoryLimits{10'000'000'000, 3};
  arm.has_sample = true;
  arm.stamp_ns = kLegacyT0 + 60;
  const double arm_dq[8] = {0.70710678118654757,
                            0,
                            0,
                            -0.70710678118654757,
                            0.17677669529663689,
                            2.0771261697354837,
                            2.165514517383802,
                            0.17677669529663689};
  std::copy(arm_dq, arm_dq + 8, arm.dq);
  frames.push_back(arm);
  LegacyFrame cam = frame("arm/cam", "world", FrameKind::kStatic, "robot-c", 6, 6000);
  cam.has_sample = true;
  const double cam_dq[8] = {0.5, 0.5, -0.5, 0.5, -0.9375, 0.1875, 0.0625, 0.8125};
  std::copy(cam_dq, cam_dq + 8, cam.dq);
  frames.push_back(cam);
  LegacyFrame idle = frame("idle", "world", FrameKind::kDynamic, "robot-c", 6, 6000);
  idle.has_sample = true;
  idle.stamp_ns = kLegacyT0 + 50;
  const double idle_dq[8] = {0, 1, 0, 0, 3.5, 0, 0, 0};
  std::copy(idle_dq, idle_dq + 8, idle.dq);
  frames.push_back(idle);
  LegacyFrame world = frame("world", "", FrameKind::kStatic, "robot-a", 1, 1000);
  world.has_sample = true;
  const double world_dq[8] = {1, 0, 0, 0, 0, 0, 0, 0};
  std::copy(world_dq, world_dq + 8, world.dq);
  frames.push_back(world);
  return frames;
}

inline void ExpectLegacyFrame(const FrameRecord& got, const LegacyFrame& want, bool with_modified) {
  SCOPED_TRACE(want.record.name);
  EXPECT_EQ(got.name, want.record.name);
  EXPECT_EQ(got.parent, want.record.parent);
  EXPECT_EQ(got.kind, want.record.kind);
  EXPECT_EQ(got.ttl_ns, want.record.ttl_ns);
  EXPECT_EQ(got.history.window_ns, want.record.history.window_ns);
  EXPECT_EQ(got.history.max_samples, want.record.history.max_samples);
  EXPECT_EQ(got.authority, want.record.authority);
  if (with_modified) {
    EXPECT_EQ(got.modified_revision, want.record.modified_revision);
  }
  EXPECT_EQ(got.last_arrival_ns, want.record.last_arrival_ns);
  ASSERT_EQ(got.samples.size(), want.has_sample ? 1u : 0u);
  if (!want.has_sample) return;
  EXPECT_EQ(got.samples[0].stamp_ns, want.stamp_ns);
  const DualQuaternion& q = got.samples[0].X_PC.dual_quaternion();
  const double dq[8] = {q.real().w(), q.real().x(), q.real().y(), q.real().z(),
                        q.dual().w(), q.dual().x(), q.dual().y(), q.dual().z()};
  for (int i = 0; i < 8; ++i) EXPECT_NEAR(dq[i], want.dq[i], 1e-15) << "component " << i;
}

}  // namespace frametree::testing

#endif  // FRAMETREE_TESTS_STORE_LEGACY_DATA_H_
