// Lookups: paths through the nearest common ancestor, modes, interpolation, errors.
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "frametree/core/frame_tree.h"
#include "gtest/gtest.h"
#include "internal/path_product.h"
#include "tree_test_util.h"

namespace frametree {
namespace {

using testing::Batch;
using testing::Dynamic;
using testing::HasCode;
using testing::kPi;
using testing::MustCommit;
using testing::Near;
using testing::NearPoint;
using testing::RotZ;
using testing::RotZThenTranslate;
using testing::Static;
using testing::Translation;

constexpr TimeNs kSec = 1'000'000'000;

LookupOptions WithPath() {
  LookupOptions o;
  o.want_path = true;
  return o;
}

// world ─ a (t = (1,0,0)) ─ b (90° about z, t = (0,2,0))
//       └ c (t = (0,0,3)) ─ d (180° about z)
class StaticTreeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    MustCommit(tree_,
               Batch(Static("world", "", RigidTransform::Identity()),
                     Static("a", "world", Translation(1, 0, 0)),
                     Static("b", "a", RotZThenTranslate(kPi / 2, 0, 2, 0)),
                     Static("c", "world", Translation(0, 0, 3)), Static("d", "c", RotZ(kPi))));
  }
  FrameTree tree_;
};

TEST_F(StaticTreeTest, LeafToRootMapsPointsAsComposedByHand) {
  auto X_wb = tree_.snapshot()->Lookup("world", "b");
  ASSERT_TRUE(X_wb.ok()) << X_wb.status();
  // p_b = (1,0,0) → in a: rotate 90° → (0,1,0), + (0,2,0) → (0,3,0); in world: + (1,0,0).
  EXPECT_TRUE(NearPoint(X_wb->X_TS * Vector3(1, 0, 0), Vector3(1, 3, 0)));
  EXPECT_EQ(X_wb->revision, 1);
  EXPECT_FALSE(X_wb->time_ns.has_value());  // static path
}

TEST_F(StaticTreeTest, RootToLeafIsTheInverse) {
  auto X_bw = tree_.snapshot()->Lookup("b", "world");
  ASSERT_TRUE(X_bw.ok());
  EXPECT_TRUE(NearPoint(X_bw->X_TS * Vector3(1, 3, 0), Vector3(1, 0, 0)));
}

TEST_F(StaticTreeTest, LeafToLeafGoesThroughTheCommonAncestor) {
  auto X_db = tree_.snapshot()->Lookup("d", "b", LookupTime::Latest(), WithPath());
  ASSERT_TRUE(X_db.ok()) << X_db.status();
  // p_b = (1,0,0) is (1,3,0) in world, (1,3,-3) in c, and d is c turned by π: (-1,-3,-3).
  EXPECT_TRUE(NearPoint(X_db->X_TS * Vector3(1, 0, 0), Vector3(-1, -3, -3)));
  EXPECT_EQ(X_db->path, (std::vector<std::string>{"b", "a", "world", "c", "d"}));
  auto X_bd = tree_.snapshot()->Lookup("b", "d");
  ASSERT_TRUE(X_bd.ok());
  EXPECT_TRUE(Near(X_bd->X_TS * X_db->X_TS, RigidTransform::Identity()));
}

TEST_F(StaticTreeTest, AncestorPathsAndIdentity) {
  auto X_ab = tree_.snapshot()->Lookup("a", "b", LookupTime::Latest(), WithPath());
  ASSERT_TRUE(X_ab.ok());
  EXPECT_EQ(X_ab->path, (std::vector<std::string>{"b", "a"}));
  auto X_bb = tree_.snapshot()->Lookup("b", "b", LookupTime::At(-5), WithPath());
  ASSERT_TRUE(X_bb.ok());
  EXPECT_TRUE(Near(X_bb->X_TS, RigidTransform::Identity()));
  EXPECT_EQ(X_bb->path, (std::vector<std::string>{"b"}));
}

TEST_F(StaticTreeTest, UnknownFrameIsNotFound) {
  EXPECT_TRUE(HasCode(tree_.snapshot()->Lookup("world", "nope").status(),
                      absl::StatusCode::kNotFound, "source frame 'nope'"));
  EXPECT_TRUE(HasCode(tree_.snapshot()->Lookup("nope", "a").status(), absl::StatusCode::kNotFound,
                      "target frame 'nope'"));
}

TEST_F(StaticTreeTest, DifferentTreesAreFailedPreconditionNamingBothRoots) {
  MustCommit(tree_, Batch(Static("map", "", RigidTransform::Identity()),
                          Static("odom", "map", Translation(1, 0, 0))));
  absl::Status s = tree_.snapshot()->Lookup("b", "odom").status();
  EXPECT_TRUE(HasCode(s, absl::StatusCode::kFailedPrecondition, "'world'"));
  EXPECT_TRUE(HasCode(s, absl::StatusCode::kFailedPrecondition, "'map'"));
}

TEST_F(StaticTreeTest, LookupByIdMatchesLookupByName) {
  auto snap = tree_.snapshot();
  const FrameId d = snap->Find("d"), b = snap->Find("b");
  ASSERT_NE(d, kNoFrame);
  auto by_id = snap->Lookup(d, b);
  auto by_name = snap->Lookup("d", "b");
  ASSERT_TRUE(by_id.ok() && by_name.ok());
  EXPECT_TRUE(Near(by_id->X_TS, by_name->X_TS, 1e-15));  // the same computation
  EXPECT_TRUE(HasCode(snap->Lookup(1000, b).status(), absl::StatusCode::kNotFound));
}

// world ─ base (dynamic: x = t/1 s for t in [0, 10 s])
//           └ arm (dynamic: rotation about z, stamps 2..6 s)
//       └ cam (dynamic, stamps 4..8 s)
class DynamicTreeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::vector<std::pair<TimeNs, RigidTransform>> base, arm, cam;
    for (int i = 0; i <= 10; ++i) base.push_back({i * kSec, Translation(i, 0, 0)});
    for (int i = 2; i <= 6; ++i) arm.push_back({i * kSec, RotZ(0.1 * i)});
    for (int i = 4; i <= 8; ++i) cam.push_back({i * kSec, Translation(0, i, 0)});
    MustCommit(tree_, Batch(Static("world", "", RigidTransform::Identity()),
                            Dynamic("base", "world", base), Dynamic("arm", "base", arm),
                            Dynamic("cam", "world", cam)));
  }
  FrameTree tree_;
};

TEST_F(DynamicTreeTest, LatestTakesEachEdgesNewestSample) {
  auto X = tree_.snapshot()->Lookup("world", "arm", LookupTime::Latest());
  ASSERT_TRUE(X.ok()) << X.status();
  EXPECT_TRUE(Near(X->X_TS, Translation(10, 0, 0) * RotZ(0.6)));
  EXPECT_EQ(X->time_ns, 6 * kSec);  // the oldest newest stamp used
}

TEST_F(DynamicTreeTest, LatestCommonUsesTheNewestTimeEveryEdgeCovers) {
  auto X = tree_.snapshot()->Lookup("cam", "arm", LookupTime::LatestCommon());
  ASSERT_TRUE(X.ok()) << X.status();
  // Newest stamps on the path: base 10 s, arm 6 s, cam 8 s: common time 6 s.
  EXPECT_EQ(X->time_ns, 6 * kSec);
  EXPECT_TRUE(Near(X->X_TS, Translation(0, 6, 0).Inverse() * Translation(6, 0, 0) * RotZ(0.6)));
}

TEST_F(DynamicTreeTest, LatestCommonOnAStaticPathHasNoTime) {
  MustCommit(tree_, Batch(Static("fixed", "world", Translation(1, 1, 1))));
  auto X = tree_.snapshot()->Lookup("world", "fixed", LookupTime::LatestCommon());
  ASSERT_TRUE(X.ok());
  EXPECT_FALSE(X->time_ns.has_value());
}

TEST_F(DynamicTreeTest, AtTimeInterpolatesEachEdge) {
  const TimeNs t = 2 * kSec + kSec / 4;  // 2.25 s
  auto X = tree_.snapshot()->Lookup("world", "arm", LookupTime::At(t));
  ASSERT_TRUE(X.ok()) << X.status();
  // Base: x = 2.25. Arm: rotation about z through its origin at 0.225 rad (both methods agree
  // for a pure rotation and for a pure translation).
  EXPECT_TRUE(Near(X->X_TS, Translation(2.25, 0, 0) * RotZ(0.225)));
  EXPECT_EQ(X->time_ns, t);
}

TEST_F(DynamicTreeTest, AtAStampIsThatSample) {
  auto X = tree_.snapshot()->Lookup("world", "cam", LookupTime::At(5 * kSec));
  ASSERT_TRUE(X.ok());
  EXPECT_TRUE(Near(X->X_TS, Translation(0, 5, 0), 1e-15));  // the sample itself
}

TEST_F(DynamicTreeTest, RangeEndsAreInclusiveToTheNanosecond) {
  auto snap = tree_.snapshot();
  EXPECT_TRUE(snap->Lookup("world", "cam", LookupTime::At(8 * kSec)).ok());
  EXPECT_TRUE(snap->Lookup("world", "cam", LookupTime::At(4 * kSec)).ok());
  EXPECT_TRUE(HasCode(snap->Lookup("world", "cam", LookupTime::At(8 * kSec + 1)).status(),
                      absl::StatusCode::kOutOfRange, "after its last sample by 1 ns"));
  EXPECT_TRUE(HasCode(snap->Lookup("world", "cam", LookupTime::At(4 * kSec - 1)).status(),
                      absl::StatusCode::kOutOfRange, "before its first sample by 1 ns"));
}

TEST_F(DynamicTreeTest, OutOfRangeNamesEdgeDirectionAndRange) {
  ErrorDetail error;
  absl::Status s =
      tree_.snapshot()->Lookup("cam", "arm", LookupTime::At(1 * kSec), {}, &error).status();
  EXPECT_TRUE(HasCode(s, absl::StatusCode::kOutOfRange, "edge 'arm'"));
  EXPECT_TRUE(HasCode(s, absl::StatusCode::kOutOfRange, "[2000000000, 6000000000]"));
  EXPECT_TRUE(HasCode(s, absl::StatusCode::kOutOfRange, "before"));
  // Walk order: from the source (arm, base) up, then from the target (cam).
  EXPECT_EQ(error.edges, (std::vector<std::string>{"arm", "cam"}));
  EXPECT_EQ(error.time_ns, 1 * kSec);
  // The first edge and its range, as the message names them.
  EXPECT_EQ(error.frame, "arm");
  EXPECT_EQ(error.available_from, 2 * kSec);
  EXPECT_EQ(error.available_until, 6 * kSec);
  // Other errors leave it empty.
  ErrorDetail other;
  EXPECT_FALSE(tree_.snapshot()->Lookup("cam", "nowhere", LookupTime::Latest(), {}, &other).ok());
  EXPECT_TRUE(other.edges.empty());
  EXPECT_TRUE(other.frame.empty());
  EXPECT_FALSE(other.time_ns.has_value());
}

TEST_F(DynamicTreeTest, LatestCommonOutOfRangeReportsTheCommonTime) {
  // cam2 covers only [0, 1 s]; arm starts at 2 s: no common time on the path.
  MustCommit(tree_, Batch(Dynamic("cam2", "world",
                                  {{0, Translation(0, 0, 0)}, {1 * kSec, Translation(0, 0, 1)}})));
  ErrorDetail error;
  absl::Status s =
      tree_.snapshot()->Lookup("cam2", "arm", LookupTime::LatestCommon(), {}, &error).status();
  EXPECT_TRUE(HasCode(s, absl::StatusCode::kOutOfRange, "edge 'arm'"));
  EXPECT_EQ(error.time_ns, 1 * kSec);
}

TEST_F(DynamicTreeTest, OnlyEdgesOnThePathAreConsulted) {
  // arm's parent base is out of range at 1.5 s? No: base covers [0, 10 s]. Use cam, whose
  // range is [4, 8] s: a child of cam queried against cam never evaluates cam's own edge.
  MustCommit(tree_, Batch(Static("lens", "cam", Translation(0, 0, 0.1))));
  auto X = tree_.snapshot()->Lookup("cam", "lens", LookupTime::At(100 * kSec));
  ASSERT_TRUE(X.ok()) << X.status();
  EXPECT_TRUE(NearPoint(X->X_TS.translation(), Vector3(0, 0, 0.1)));
  EXPECT_TRUE(
      HasCode(tree_.snapshot()->Lookup("world", "lens", LookupTime::At(100 * kSec)).status(),
              absl::StatusCode::kOutOfRange, "edge 'cam'"));
}

TEST_F(DynamicTreeTest, DynamicFrameWithoutSamplesIsOutOfRange) {
  MustCommit(tree_, Batch(Dynamic("empty", "world", {})));
  for (LookupTime t : {LookupTime::Latest(), LookupTime::LatestCommon(), LookupTime::At(0)}) {
    EXPECT_TRUE(HasCode(tree_.snapshot()->Lookup("world", "empty", t).status(),
                        absl::StatusCode::kOutOfRange, "no samples"));
  }
}

TEST(Interpolation, ScLerpIsTheDefaultAndSlerpLerpOnRequest) {
  FrameTree tree;
  // From the identity to 90° about z with a translation of (2, 0, 0): the screw and the
  // slerp+lerp curves share the rotation but not the translation.
  const RigidTransform X0 = RigidTransform::Identity();
  const RigidTransform X1 = RotZThenTranslate(kPi / 2, 2, 0, 0);
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Dynamic("d", "world", {{0, X0}, {10 * kSec, X1}})));
  auto snap = tree.snapshot();
  auto sc = snap->Lookup("world", "d", LookupTime::At(5 * kSec));
  auto sl = snap->Lookup("world", "d", LookupTime::At(5 * kSec),
                         LookupOptions{Interpolation::kSlerpLerp});
  ASSERT_TRUE(sc.ok() && sl.ok());
  // tf2's curve: 45° and the midpoint (1, 0, 0).
  EXPECT_TRUE(Near(sl->X_TS, RotZThenTranslate(kPi / 4, 1, 0, 0)));
  // The screw: a rotation about the z line through the fixed point c of X1 (R c + t = c),
  // c = (1, 1, 0); halfway is 45° about that line: t = c − R(45°) c = (1, 1 − √2, 0).
  EXPECT_TRUE(Near(sc->X_TS, RotZThenTranslate(kPi / 4, 1, 1 - std::sqrt(2.0), 0)));
  EXPECT_NEAR(sc->X_TS.RotationAngleTo(sl->X_TS), 0, 1e-12);  // same rotation part
  EXPECT_GT(sc->X_TS.TranslationDistanceTo(sl->X_TS), 0.4);   // different translations
}

TEST(Interpolation, EpochScaleStampsUseExactIntegerDifferences) {
  FrameTree tree;
  const TimeNs t0 = 1'700'000'000'123'456'789;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Dynamic("d", "world",
                                 {{t0, Translation(0, 0, 0)}, {t0 + kSec, Translation(1, 0, 0)}})));
  // 1 ns after the first stamp: u = 1e-9 exactly (a float64-seconds clock would be 100s of ns
  // off at this epoch).
  auto X = tree.snapshot()->Lookup("world", "d", LookupTime::At(t0 + 1));
  ASSERT_TRUE(X.ok());
  EXPECT_NEAR(X->X_TS.translation().x, 1e-9, 1e-24);  // 1e-24: a few ulps of 1e-9
  EXPECT_EQ(X->time_ns, t0 + 1);
}

TEST(TimeTravel, TargetAtOneTimeSourceAtAnotherThroughAFixedFrame) {
  FrameTree tree;
  // The robot drives along x at 1 m/s; a camera on it is static.
  std::vector<std::pair<TimeNs, RigidTransform>> drive;
  for (int i = 0; i <= 10; ++i) drive.push_back({i * kSec, Translation(i, 0, 0)});
  MustCommit(tree,
             Batch(Static("odom", "", RigidTransform::Identity()), Dynamic("robot", "odom", drive),
                   Static("camera", "robot", Translation(0, 0, 1))));
  // Where is the camera as it was at 7 s, seen from the robot as it was at 3 s, through odom?
  auto X = tree.snapshot()->LookupTimeTravel("robot", LookupTime::At(3 * kSec), "camera",
                                             LookupTime::At(7 * kSec), "odom", WithPath());
  ASSERT_TRUE(X.ok()) << X.status();
  EXPECT_TRUE(NearPoint(X->X_TS.translation(), Vector3(4, 0, 1)));
  EXPECT_EQ(X->time_ns, 3 * kSec);
  EXPECT_EQ(X->source_time_ns, 7 * kSec);
  EXPECT_EQ(X->path, (std::vector<std::string>{"camera", "robot", "odom", "robot"}));
  EXPECT_TRUE(HasCode(tree.snapshot()
                          ->LookupTimeTravel("robot", LookupTime::At(3 * kSec), "camera",
                                             LookupTime::At(70 * kSec), "odom")
                          .status(),
                      absl::StatusCode::kOutOfRange, "edge 'robot'"));
  EXPECT_TRUE(HasCode(tree.snapshot()
                          ->LookupTimeTravel("robot", LookupTime::At(3 * kSec), "camera",
                                             LookupTime::At(7 * kSec), "nowhere")
                          .status(),
                      absl::StatusCode::kNotFound, "fixed frame 'nowhere'"));
}

// Lookups compose paths with 4-wide vector code on AVX2 CPUs and with scalar products
// elsewhere; the fast walk (no path asked) and the slow one (path asked) share that product.
// All of them must give the same bits, on long paths of
// static and dynamic edges, and after frames change kind (a retyped frame's latest pose is the
// new one).
TEST(LookupPathsTest, FastAndSlowWalksAgreeBitForBit) {
  FrameTree tree;
  std::mt19937_64 rng(42);
  std::normal_distribution<double> n(0, 1);
  const auto random_pose = [&] {
    return RigidTransform::FromRotationTranslation(
        Quaternion(n(rng), n(rng), n(rng), n(rng)).Normalized(), Vector3(n(rng), n(rng), n(rng)));
  };
  WriteBatch b;
  b.ops.push_back(Static("world", "", RigidTransform::Identity()));
  for (char side : {'a', 'b'}) {
    for (int i = 1; i <= 40; ++i) {
      const std::string name = std::string(1, side) + std::to_string(i);
      const std::string parent = i == 1 ? "world" : std::string(1, side) + std::to_string(i - 1);
      if (i % 3 == 0) {
        b.ops.push_back(Static(name, parent, random_pose()));
      } else {
        b.ops.push_back(Dynamic(
            name, parent,
            {{1 * kSec, random_pose()}, {2 * kSec, random_pose()}, {3 * kSec, random_pose()}}));
      }
    }
  }
  MustCommit(tree, std::move(b));
  // Fast walk with the vector form (where the CPU has it) against the slow walk with the
  // scalar form.
  const auto check = [&](const std::string& target, const std::string& source, bool at = true) {
    auto snap = tree.snapshot();
    std::vector<LookupTime> times = {LookupTime::Latest()};
    if (at) times.push_back(LookupTime::At(2 * kSec + kSec / 3));
    for (LookupTime time : times) {
      tree_internal::UseVectorPathProduct(true);
      absl::StatusOr<LookupResult> fast = snap->Lookup(target, source, time);
      tree_internal::UseVectorPathProduct(false);
      absl::StatusOr<LookupResult> slow = snap->Lookup(target, source, time, WithPath());
      tree_internal::UseVectorPathProduct(true);
      ASSERT_TRUE(fast.ok()) << fast.status();
      ASSERT_TRUE(slow.ok()) << slow.status();
      EXPECT_FALSE(slow->path.empty());
      const DualQuaternion& f = fast->X_TS.dual_quaternion();
      const DualQuaternion& s = slow->X_TS.dual_quaternion();
      for (const auto& [x, y] : {std::pair{f.real(), s.real()}, std::pair{f.dual(), s.dual()}}) {
        EXPECT_EQ(x.w(), y.w()) << target << " <- " << source;
        EXPECT_EQ(x.x(), y.x()) << target << " <- " << source;
        EXPECT_EQ(x.y(), y.y()) << target << " <- " << source;
        EXPECT_EQ(x.z(), y.z()) << target << " <- " << source;
      }
      EXPECT_EQ(fast->time_ns, slow->time_ns);
    }
  };
  for (int d : {1, 3, 7, 8, 9, 16, 31, 40}) {
    check("world", "a" + std::to_string(d));
    check("b" + std::to_string(d), "a" + std::to_string(d));
    check("a" + std::to_string(d), "b40");
  }
  // Retype a static frame to dynamic and a dynamic one to static; the fast walk must use the
  // new poses (and agree with the slow one).
  const RigidTransform X3 = random_pose(), X4 = random_pose();
  MustCommit(tree, Batch(Dynamic("a3", "a2", {{5 * kSec, X3}}), Static("a4", "a3", X4)));
  absl::StatusOr<LookupResult> X_a3_a4 = tree.snapshot()->Lookup("a3", "a4");
  ASSERT_TRUE(X_a3_a4.ok()) << X_a3_a4.status();
  EXPECT_TRUE(Near(X_a3_a4->X_TS, X4));
  absl::StatusOr<LookupResult> X_a2_a3 = tree.snapshot()->Lookup("a2", "a3");
  ASSERT_TRUE(X_a2_a3.ok()) << X_a2_a3.status();
  EXPECT_TRUE(Near(X_a2_a3->X_TS, X3));
  EXPECT_EQ(X_a2_a3->time_ns, 5 * kSec);
  // (a3's history is now [5 s, 5 s]: only latest lookups cross it.)
  check("world", "a40", false);
  check("b40", "a40", false);
  check("b40", "b2");
}

}  // namespace
}  // namespace frametree
