// Write-side rules of the frame tree: batches, revisions, errors, history, moves
// (tree_writer.cc).
#include <string>
#include <vector>

#include "frametree/core/frame_tree.h"
#include "gtest/gtest.h"
#include "tree_test_util.h"

namespace frametree {
namespace {

using testing::Batch;
using testing::Dynamic;
using testing::FakeClock;
using testing::HasCode;
using testing::kPi;
using testing::MustCommit;
using testing::NearPoint;
using testing::RotZ;
using testing::Static;
using testing::Translation;
using testing::WithClock;

constexpr TimeNs kSec = 1'000'000'000;

TEST(FrameTreeBatch, RevisionsStartAtOneAndIncrement) {
  FrameTree tree;
  EXPECT_EQ(tree.revision(), 0);
  EXPECT_EQ(tree.snapshot()->frame_count(), 0);
  EXPECT_EQ(MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()))), 1);
  EXPECT_EQ(MustCommit(tree, Batch(Static("a", "world", Translation(1, 0, 0)))), 2);
  EXPECT_EQ(tree.revision(), 2);
  EXPECT_EQ(tree.snapshot()->revision(), 2);
  EXPECT_EQ(tree.snapshot()->frame_count(), 2);
}

TEST(FrameTreeBatch, EmptyBatchIsInvalid) {
  FrameTree tree;
  EXPECT_TRUE(HasCode(tree.Commit(WriteBatch{}).status(), absl::StatusCode::kInvalidArgument,
                      "no operations"));
  EXPECT_EQ(tree.revision(), 0);
}

TEST(FrameTreeBatch, IsAllOrNothing) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity())));
  // The first two operations are valid, the third names a missing parent.
  absl::Status s = tree.Commit(Batch(Static("a", "world", Translation(1, 0, 0)),
                                     Static("b", "a", Translation(0, 1, 0)),
                                     Static("c", "nowhere", Translation(0, 0, 1))))
                       .status();
  EXPECT_TRUE(HasCode(s, absl::StatusCode::kNotFound, "ops[2].parent"));
  EXPECT_TRUE(HasCode(s, absl::StatusCode::kNotFound, "'nowhere'"));
  EXPECT_EQ(tree.revision(), 1);
  EXPECT_FALSE(tree.snapshot()->Contains("a"));
  EXPECT_FALSE(tree.snapshot()->Contains("b"));
}

TEST(FrameTreeBatch, LaterOperationsSeeEarlierOnesOfTheSameBatch) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Static("a", "world", Translation(1, 0, 0)),
                         Static("b", "a", Translation(0, 2, 0))));
  auto X = tree.snapshot()->Lookup("world", "b");
  ASSERT_TRUE(X.ok()) << X.status();
  EXPECT_TRUE(NearPoint(X->X_TS.translation(), Vector3(1, 2, 0)));
}

TEST(FrameTreeBatch, InvalidNamesAreRejectedNamingFieldAndRule) {
  FrameTree tree;
  EXPECT_TRUE(HasCode(tree.Commit(Batch(Static("/world", "", RigidTransform::Identity()))).status(),
                      absl::StatusCode::kInvalidArgument, "ops[0].name"));
  EXPECT_TRUE(
      HasCode(tree.Commit(Batch(Static("ok", "bad parent", RigidTransform::Identity()))).status(),
              absl::StatusCode::kInvalidArgument, "ops[0].parent"));
  EXPECT_TRUE(HasCode(tree.Commit(Batch(Static("a//b", "", RigidTransform::Identity()))).status(),
                      absl::StatusCode::kInvalidArgument, "'//'"));
  EXPECT_EQ(tree.revision(), 0);
}

TEST(FrameTreeBatch, StaticFrameTakesAtMostOnePoseAndNoTtl) {
  FrameTree tree;
  PutFrame two = Static("a", "", RigidTransform::Identity());
  two.poses.push_back(two.poses[0]);
  EXPECT_TRUE(HasCode(tree.Commit(Batch(two)).status(), absl::StatusCode::kInvalidArgument,
                      "at most one pose"));
  PutFrame ttl = Static("a", "", RigidTransform::Identity());
  ttl.ttl_ns = kSec;
  EXPECT_TRUE(
      HasCode(tree.Commit(Batch(ttl)).status(), absl::StatusCode::kInvalidArgument, "ttl_ns"));
  PutFrame dyn = Dynamic("d", "", {});
  dyn.ttl_ns = -1;
  EXPECT_TRUE(HasCode(tree.Commit(Batch(dyn)).status(), absl::StatusCode::kInvalidArgument,
                      "ttl_ns must be >= 0"));
  PutFrame window = Dynamic("d", "", {});
  window.history = HistoryLimits{0, 10};
  EXPECT_TRUE(HasCode(tree.Commit(Batch(window)).status(), absl::StatusCode::kInvalidArgument,
                      "window_ns"));
}

// A static put without a pose: a new root is the identity, a new child is refused, and an
// existing static frame keeps its pose, also when it is re-parented.
TEST(FrameTreeBatch, StaticPutWithoutPoseKeepsThePose) {
  FrameTree tree;
  PutFrame root = Static("w", "", RigidTransform::Identity());
  root.poses.clear();
  ASSERT_TRUE(tree.Commit(Batch(root)).ok());
  ASSERT_TRUE(tree.Commit(Batch(Static("v", "", RigidTransform::Identity()))).ok());
  PutFrame child = Static("c", "w", RigidTransform::Identity());
  child.poses.clear();
  EXPECT_TRUE(HasCode(tree.Commit(Batch(child)).status(), absl::StatusCode::kInvalidArgument,
                      "ops[0].pose"));
  const RigidTransform X_WC = RigidTransform::FromRotationTranslation(
      Quaternion::FromAxisAngle(Vector3(0, 0, 1), 0.5), Vector3(1, 2, 3));
  ASSERT_TRUE(tree.Commit(Batch(Static("c", "w", X_WC))).ok());
  PutFrame moved = Static("c", "v", RigidTransform::Identity());
  moved.poses.clear();
  ASSERT_TRUE(tree.Commit(Batch(moved)).ok());
  absl::StatusOr<FrameRecord> c = tree.snapshot()->GetFrame("c", true);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->parent, "v");
  ASSERT_EQ(c->samples.size(), 1u);
  EXPECT_LT(c->samples[0].X_PC.TranslationDistanceTo(X_WC), 1e-12);
  EXPECT_LT(c->samples[0].X_PC.RotationAngleTo(X_WC), 1e-12);
}

TEST(FrameTreeBatch, SelfParentAndCyclesAreFailedPrecondition) {
  FrameTree tree;
  MustCommit(tree,
             Batch(Static("world", "", RigidTransform::Identity()),
                   Static("a", "world", Translation(1, 0, 0)),
                   Static("b", "a", Translation(1, 0, 0)), Static("c", "b", Translation(1, 0, 0))));
  EXPECT_TRUE(HasCode(tree.Commit(Batch(Static("a", "a", RigidTransform::Identity()))).status(),
                      absl::StatusCode::kFailedPrecondition, "its own parent"));
  EXPECT_TRUE(HasCode(tree.Commit(Batch(Static("a", "c", RigidTransform::Identity()))).status(),
                      absl::StatusCode::kFailedPrecondition, "cycle"));
  EXPECT_EQ(tree.revision(), 1);
  // Re-parenting to a non-descendant is fine, and moves the subtree with it.
  MustCommit(tree, Batch(Static("b", "world", Translation(0, 5, 0))));
  auto X = tree.snapshot()->Lookup("world", "c");
  ASSERT_TRUE(X.ok()) << X.status();
  EXPECT_TRUE(NearPoint(X->X_TS.translation(), Vector3(1, 5, 0)));
  EXPECT_EQ(tree.snapshot()->GetFrame("c")->depth, 2);
}

TEST(FrameTreeBatch, ReparentingClearsHistory) {
  FakeClock clock;
  FrameTree tree(WithClock(clock));
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Static("other", "world", Translation(0, 0, 1)),
                         Dynamic("d", "world",
                                 {{1 * kSec, Translation(1, 0, 0)},
                                  {2 * kSec, Translation(2, 0, 0)},
                                  {3 * kSec, Translation(3, 0, 0)}})));
  EXPECT_EQ(tree.snapshot()->GetFrame("d")->samples.size(), 3u);
  auto event = tree.Commit(Batch(Dynamic("d", "other", {{4 * kSec, Translation(4, 0, 0)}})));
  ASSERT_TRUE(event.ok()) << event.status();
  ASSERT_EQ((*event)->changes.size(), 1u);
  EXPECT_EQ((*event)->changes[0].kind, ChangeKind::kReparented);
  EXPECT_EQ((*event)->changes[0].parent, "other");
  auto record = tree.snapshot()->GetFrame("d");
  ASSERT_TRUE(record.ok());
  ASSERT_EQ(record->samples.size(), 1u);
  EXPECT_EQ(record->samples[0].stamp_ns, 4 * kSec);
  EXPECT_TRUE(HasCode(tree.snapshot()->Lookup("other", "d", LookupTime::At(2 * kSec)).status(),
                      absl::StatusCode::kOutOfRange, "'d'"));
}

TEST(FrameTreeBatch, ChangingKindClearsHistory) {
  FrameTree tree;
  MustCommit(tree,
             Batch(Dynamic("d", "",
                           {{1 * kSec, Translation(1, 0, 0)}, {2 * kSec, Translation(2, 0, 0)}})));
  auto event = tree.Commit(Batch(Static("d", "", Translation(7, 0, 0))));
  ASSERT_TRUE(event.ok());
  EXPECT_EQ((*event)->changes[0].kind, ChangeKind::kRetyped);
  auto record = tree.snapshot()->GetFrame("d");
  EXPECT_EQ(record->kind, FrameKind::kStatic);
  ASSERT_EQ(record->samples.size(), 1u);
  EXPECT_TRUE(NearPoint(record->samples[0].X_PC.translation(), Vector3(7, 0, 0)));
  MustCommit(tree, Batch(Dynamic("d", "", {{5 * kSec, Translation(5, 0, 0)}})));
  EXPECT_EQ(tree.snapshot()->GetFrame("d")->samples.size(), 1u);
}

TEST(FrameTreeBatch, DeleteNeedsRecursiveForChildren) {
  FrameTree tree;
  MustCommit(
      tree,
      Batch(Static("world", "", RigidTransform::Identity()),
            Static("a", "world", Translation(1, 0, 0)), Static("b", "a", Translation(1, 0, 0)),
            Static("c", "b", Translation(1, 0, 0)), Static("keep", "world", Translation(1, 0, 0))));
  EXPECT_TRUE(HasCode(tree.Commit(Batch(DeleteFrame{"a", false})).status(),
                      absl::StatusCode::kFailedPrecondition, "recursive"));
  EXPECT_TRUE(HasCode(tree.Commit(Batch(DeleteFrame{"ghost", false})).status(),
                      absl::StatusCode::kNotFound, "'ghost'"));
  EXPECT_EQ(tree.revision(), 1);
  auto event = tree.Commit(Batch(DeleteFrame{"a", true}));
  ASSERT_TRUE(event.ok()) << event.status();
  std::vector<std::string> deleted;
  for (const FrameChange& c : (*event)->changes) {
    EXPECT_EQ(c.kind, ChangeKind::kDeleted);
    deleted.push_back(c.frame);
  }
  std::sort(deleted.begin(), deleted.end());
  EXPECT_EQ(deleted, (std::vector<std::string>{"a", "b", "c"}));
  auto snap = tree.snapshot();
  EXPECT_FALSE(snap->Contains("a"));
  EXPECT_FALSE(snap->Contains("c"));
  EXPECT_TRUE(snap->Contains("keep"));
  EXPECT_EQ(snap->frame_count(), 2);
  EXPECT_EQ(snap->GetFrame("world")->child_count, 1);
  // A leaf needs no flag, and a deleted name can be created again.
  MustCommit(tree, Batch(DeleteFrame{"keep", false}, Static("a", "world", Translation(9, 0, 0))));
  auto X = tree.snapshot()->Lookup("world", "a");
  ASSERT_TRUE(X.ok());
  EXPECT_TRUE(NearPoint(X->X_TS.translation(), Vector3(9, 0, 0)));
}

TEST(FrameTreeBatch, CompareAndSetOnExpectedRevision) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity())));
  WriteBatch stale = Batch(Static("a", "world", Translation(1, 0, 0)));
  stale.expected_revision = 0;
  EXPECT_TRUE(HasCode(tree.Commit(stale).status(), absl::StatusCode::kAborted, "revision 1"));
  EXPECT_FALSE(tree.snapshot()->Contains("a"));
  WriteBatch fresh = Batch(Static("a", "world", Translation(1, 0, 0)));
  fresh.expected_revision = 1;
  EXPECT_EQ(MustCommit(tree, fresh), 2);
}

TEST(FrameTreeBatch, RecordsTheAuthority) {
  FrameTree tree;
  WriteBatch b = Batch(Static("world", "", RigidTransform::Identity()));
  b.authority = "alice";
  auto event = tree.Commit(b);
  ASSERT_TRUE(event.ok());
  EXPECT_EQ((*event)->authority, "alice");
  EXPECT_EQ(tree.snapshot()->GetFrame("world")->authority, "alice");
  WriteBatch c = Batch(Static("world", "", Translation(1, 0, 0)));
  c.authority = "bob";
  MustCommit(tree, c);
  EXPECT_EQ(tree.snapshot()->GetFrame("world")->authority, "bob");
  EXPECT_EQ(tree.snapshot()->GetFrame("world")->modified_revision, 2);
}

TEST(FrameTreeBatch, UnstampedSampleTakesCommitTime) {
  FakeClock clock;
  clock.now = 1'700'000'000'123'456'789;
  FrameTree tree(WithClock(clock));
  PutFrame d = Dynamic("d", "", {});
  d.poses.push_back(PoseInput{std::nullopt, Translation(1, 0, 0)});
  auto event = tree.Commit(Batch(d));
  ASSERT_TRUE(event.ok());
  EXPECT_EQ((*event)->commit_time_ns, clock.now);
  auto record = tree.snapshot()->GetFrame("d");
  ASSERT_EQ(record->samples.size(), 1u);
  EXPECT_EQ(record->samples[0].stamp_ns, clock.now);
  // The event carries the stamp that was used, so a replay is exact.
  const auto& put = std::get<PutFrame>((*event)->batch.ops[0]);
  EXPECT_EQ(put.poses[0].stamp_ns, clock.now);
}

// ---- History ----

TEST(FrameTreeHistory, LateSampleInsideWindowIsInsertedInOrder) {
  FrameTree tree;
  MustCommit(tree,
             Batch(Dynamic("d", "",
                           {{1 * kSec, Translation(1, 0, 0)}, {3 * kSec, Translation(3, 0, 0)}})));
  MustCommit(tree, Batch(Dynamic("d", "", {{2 * kSec, Translation(20, 0, 0)}})));
  auto record = tree.snapshot()->GetFrame("d");
  ASSERT_EQ(record->samples.size(), 3u);
  EXPECT_EQ(record->samples[0].stamp_ns, 1 * kSec);
  EXPECT_EQ(record->samples[1].stamp_ns, 2 * kSec);
  EXPECT_EQ(record->samples[2].stamp_ns, 3 * kSec);
}

TEST(FrameTreeHistory, LateSampleIsInterpolatedAgainst) {
  FrameTree tree;
  MustCommit(tree,
             Batch(Static("world", "", RigidTransform::Identity()),
                   Dynamic("d", "world",
                           {{1 * kSec, Translation(1, 0, 0)}, {3 * kSec, Translation(3, 0, 0)}})));
  MustCommit(tree, Batch(Dynamic("d", "world", {{2 * kSec, Translation(20, 0, 0)}})));
  auto X = tree.snapshot()->Lookup("world", "d", LookupTime::At(1'500'000'000));
  ASSERT_TRUE(X.ok()) << X.status();
  // Pure translation: both methods give the midpoint of x=1 and x=20.
  EXPECT_TRUE(NearPoint(X->X_TS.translation(), Vector3(10.5, 0, 0)));
}

TEST(FrameTreeHistory, SampleAtExistingStampReplacesItAndIsAChange) {
  FrameTree tree;
  MustCommit(tree,
             Batch(Static("world", "", RigidTransform::Identity()),
                   Dynamic("d", "world",
                           {{1 * kSec, Translation(1, 0, 0)}, {2 * kSec, Translation(2, 0, 0)}})));
  auto before = tree.snapshot();
  auto event = tree.Commit(Batch(Dynamic("d", "world", {{1 * kSec, Translation(-5, 0, 0)}})));
  ASSERT_TRUE(event.ok()) << event.status();
  EXPECT_EQ((*event)->revision, 2);
  ASSERT_EQ((*event)->changes.size(), 1u);
  EXPECT_EQ((*event)->changes[0].kind, ChangeKind::kUpdated);
  auto record = tree.snapshot()->GetFrame("d");
  ASSERT_EQ(record->samples.size(), 2u);
  EXPECT_TRUE(NearPoint(record->samples[0].X_PC.translation(), Vector3(-5, 0, 0)));
  // The old snapshot still sees the value it had.
  auto old = before->Lookup("world", "d", LookupTime::At(1 * kSec));
  ASSERT_TRUE(old.ok());
  EXPECT_TRUE(NearPoint(old->X_TS.translation(), Vector3(1, 0, 0)));
}

TEST(FrameTreeHistory, SampleOlderThanWindowIsRejectedNamingTheWindow) {
  FrameTree tree;
  PutFrame d = Dynamic("d", "", {{20 * kSec, Translation(0, 0, 0)}});
  d.history = HistoryLimits{5 * kSec, 100};
  MustCommit(tree, Batch(d));
  // Exactly at the window's edge is accepted (inclusive), one ns before is not.
  MustCommit(tree, Batch(Dynamic("d", "", {{15 * kSec, Translation(1, 0, 0)}})));
  absl::Status s =
      tree.Commit(Batch(Dynamic("d", "", {{15 * kSec - 1, Translation(0, 0, 0)}}))).status();
  EXPECT_TRUE(HasCode(s, absl::StatusCode::kOutOfRange, "window_ns = 5000000000"));
  EXPECT_TRUE(HasCode(s, absl::StatusCode::kOutOfRange, "'d'"));
  EXPECT_EQ(tree.revision(), 2);
}

TEST(FrameTreeHistory, WindowAndCountBoundTheHistory) {
  FrameTree tree;
  PutFrame d = Dynamic("d", "", {});
  d.history = HistoryLimits{10 * kSec, 1000};
  for (int i = 0; i <= 30; ++i) d.poses.push_back(PoseInput{i * kSec, Translation(i, 0, 0)});
  MustCommit(tree, Batch(d));
  auto record = tree.snapshot()->GetFrame("d");
  // Newest 30 s, window 10 s: stamps 20..30 stay (inclusive).
  ASSERT_EQ(record->samples.size(), 11u);
  EXPECT_EQ(record->samples.front().stamp_ns, 20 * kSec);
  EXPECT_EQ(record->samples.back().stamp_ns, 30 * kSec);

  PutFrame e = Dynamic("e", "", {});
  e.history = HistoryLimits{1000 * kSec, 5};
  MustCommit(tree, Batch(e));
  for (int i = 0; i < 12; ++i) {  // one sample per commit exercises the in-place append
    MustCommit(tree, Batch(Dynamic("e", "", {{i * kSec, Translation(i, 0, 0)}})));
  }
  record = tree.snapshot()->GetFrame("e");
  ASSERT_EQ(record->samples.size(), 5u);
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(record->samples[i].stamp_ns, (7 + i) * kSec);
    EXPECT_TRUE(NearPoint(record->samples[i].X_PC.translation(), Vector3(7 + i, 0, 0)));
  }
}

TEST(FrameTreeHistory, DefaultLimitsAreTenSecondsAndThousandSamples) {
  FrameTree tree;
  MustCommit(tree, Batch(Dynamic("d", "", {})));
  auto record = tree.snapshot()->GetFrame("d");
  EXPECT_EQ(record->history.window_ns, 10 * kSec);
  EXPECT_EQ(record->history.max_samples, 1000);
  PutFrame many = Dynamic("d", "", {});
  for (int i = 0; i < 1500; ++i)
    many.poses.push_back(PoseInput{i * 1'000'000, RigidTransform::Identity()});
  MustCommit(tree, Batch(many));
  EXPECT_EQ(tree.snapshot()->GetFrame("d")->samples.size(), 1000u);
}

// ---- Moves ----

TEST(FrameTreeMove, InParentPremultipliesAndInFramePostmultiplies) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Static("p", "world", Translation(1, 0, 0)),
                         Static("f", "world", Translation(1, 0, 0))));
  // Δ = 90° about z. In the parent: X ← Δ·X rotates the offset too: t = (0, 1, 0).
  // In the frame: X ← X·Δ keeps the origin: t = (1, 0, 0), and the frame turns.
  MustCommit(tree, Batch(MoveFrame{"p", RotZ(kPi / 2), MoveFrame::Side::kInParent, std::nullopt},
                         MoveFrame{"f", RotZ(kPi / 2), MoveFrame::Side::kInFrame, std::nullopt}));
  auto snap = tree.snapshot();
  auto X_wp = snap->Lookup("world", "p");
  auto X_wf = snap->Lookup("world", "f");
  ASSERT_TRUE(X_wp.ok() && X_wf.ok());
  EXPECT_TRUE(NearPoint(X_wp->X_TS.translation(), Vector3(0, 1, 0)));
  EXPECT_TRUE(NearPoint(X_wf->X_TS.translation(), Vector3(1, 0, 0)));
  // A point 1 m along the frame's x: in the world, (0, 1, 0) + (0, 1, 0) and (1, 0, 0) + (0, 1, 0).
  EXPECT_TRUE(NearPoint(X_wp->X_TS * Vector3(1, 0, 0), Vector3(0, 2, 0)));
  EXPECT_TRUE(NearPoint(X_wf->X_TS * Vector3(1, 0, 0), Vector3(1, 1, 0)));
}

TEST(FrameTreeMove, MovesComposeOnTheNewestValueInsideTheBatch) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("f", "", RigidTransform::Identity())));
  MustCommit(tree, Batch(MoveFrame{"f", Translation(1, 0, 0), MoveFrame::Side::kInParent, {}},
                         MoveFrame{"f", Translation(0, 2, 0), MoveFrame::Side::kInParent, {}},
                         MoveFrame{"f", RotZ(kPi), MoveFrame::Side::kInParent, {}}));
  auto record = tree.snapshot()->GetFrame("f");
  // (1, 2, 0) rotated by π about z.
  EXPECT_TRUE(NearPoint(record->samples[0].X_PC.translation(), Vector3(-1, -2, 0)));
}

TEST(FrameTreeMove, DynamicFrameGetsANewSampleFromItsNewest) {
  FakeClock clock;
  clock.now = 50 * kSec;
  FrameTree tree(WithClock(clock));
  MustCommit(
      tree, Batch(Dynamic("d", "",
                          {{40 * kSec, Translation(1, 0, 0)}, {45 * kSec, Translation(2, 0, 0)}})));
  MustCommit(tree, Batch(MoveFrame{"d", Translation(0, 0, 1), MoveFrame::Side::kInFrame, {}}));
  auto record = tree.snapshot()->GetFrame("d");
  ASSERT_EQ(record->samples.size(), 3u);
  EXPECT_EQ(record->samples[2].stamp_ns, 50 * kSec);
  EXPECT_TRUE(NearPoint(record->samples[2].X_PC.translation(), Vector3(2, 0, 1)));
  // No sample to move from.
  MustCommit(tree, Batch(Dynamic("empty", "", {})));
  EXPECT_TRUE(HasCode(
      tree.Commit(Batch(MoveFrame{"empty", Translation(1, 0, 0), MoveFrame::Side::kInParent, {}}))
          .status(),
      absl::StatusCode::kFailedPrecondition, "no sample"));
  EXPECT_TRUE(HasCode(
      tree.Commit(Batch(MoveFrame{"ghost", Translation(1, 0, 0), MoveFrame::Side::kInParent, {}}))
          .status(),
      absl::StatusCode::kNotFound, "'ghost'"));
}

}  // namespace
}  // namespace frametree
