// What tree_bench's benchmarks share: random poses, and a frame tree and a tf2 buffer loaded
// with the same two chains. A root "world" with chains a1..aD and b1..bD, every edge dynamic
// with kStamps stamps kStep apart.
#ifndef FRAMETREE_BENCH_TREE_BENCH_CHAINS_H_
#define FRAMETREE_BENCH_TREE_BENCH_CHAINS_H_

#include <cmath>
#include <cstdlib>
#include <optional>
#include <random>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/quaternion.h"
#include "frametree/core/rigid_transform.h"
#include "tree_bench_tf2.h"

namespace frametree::tree_bench {

inline constexpr int kStamps = 20;
inline constexpr TimeNs kStep = 10'000'000;                         // 10 ms
inline constexpr TimeNs kT0 = 1'000'000'000'000;                    // 1000 s
inline constexpr TimeNs kInterpTime = kT0 + 9 * kStep + 3'000'000;  // between stamps 9 and 10

using Pose = tf2_baseline::Pose;

inline Pose RandomPose(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  Pose p;
  p.qw = n(rng);
  p.qx = n(rng);
  p.qy = n(rng);
  p.qz = n(rng);
  p.tx = n(rng);
  p.ty = n(rng);
  p.tz = n(rng);
  const double norm = std::sqrt(p.qw * p.qw + p.qx * p.qx + p.qy * p.qy + p.qz * p.qz);
  p.qw /= norm;
  p.qx /= norm;
  p.qy /= norm;
  p.qz /= norm;
  return p;
}

inline RigidTransform ToRigid(const Pose& p) {
  return RigidTransform::FromRotationTranslation(Quaternion(p.qw, p.qx, p.qy, p.qz),
                                                 Vector3(p.tx, p.ty, p.tz));
}

inline std::string Name(char branch, int i) {
  return i == 0 ? "world" : absl::StrCat(std::string(1, branch), i);
}

inline void Check(bool ok) {
  if (!ok) std::abort();  // a benchmark of failing lookups would measure the wrong thing
}

// Both libraries loaded with the same two chains.
struct Chains {
  explicit Chains(int depth) : depth(depth), tf2(10.0) {
    std::mt19937_64 rng(20240611);
    WriteBatch batch;
    PutFrame world;
    world.name = "world";
    world.poses.push_back(PoseInput{std::nullopt, RigidTransform::Identity()});
    batch.ops.push_back(world);
    for (char branch : {'a', 'b'}) {
      for (int i = 1; i <= depth; ++i) {
        PutFrame f;
        f.name = Name(branch, i);
        f.parent = Name(branch, i - 1);
        f.kind = FrameKind::kDynamic;
        for (int s = 0; s < kStamps; ++s) {
          const Pose p = RandomPose(rng);
          const TimeNs t = kT0 + s * kStep;
          f.poses.push_back(PoseInput{t, ToRigid(p)});
          Check(tf2.Set(f.parent, f.name, t, p));
        }
        batch.ops.push_back(std::move(f));
      }
    }
    if (!tree.Commit(std::move(batch)).ok()) std::abort();
    leaf_a = Name('a', depth);
    leaf_b = Name('b', depth);
  }
  int depth;
  FrameTree tree;
  tf2_baseline::Buffer tf2;
  std::string leaf_a, leaf_b;
};

}  // namespace frametree::tree_bench

#endif  // FRAMETREE_BENCH_TREE_BENCH_CHAINS_H_
