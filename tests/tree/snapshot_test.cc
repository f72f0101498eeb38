// Snapshots, retention, the change feed, pair watches, replay and restore.
#include <string>
#include <thread>
#include <vector>

#include "absl/time/clock.h"
#include "frametree/core/frame_tree.h"
#include "gtest/gtest.h"
#include "tree_test_util.h"

namespace frametree {
namespace {

using testing::Batch;
using testing::Dynamic;
using testing::FakeClock;
using testing::HasCode;
using testing::MustCommit;
using testing::Near;
using testing::NearPoint;
using testing::RotZ;
using testing::Static;
using testing::Translation;

constexpr TimeNs kSec = 1'000'000'000;

TEST(Snapshots, AnOldSnapshotNeverChanges) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Static("a", "world", Translation(1, 0, 0))));
  std::shared_ptr<const Snapshot> r1 = tree.snapshot();
  MustCommit(tree, Batch(Static("a", "world", Translation(2, 0, 0)),
                         Static("b", "a", Translation(0, 1, 0))));
  MustCommit(tree, Batch(DeleteFrame{"b", false}));
  EXPECT_EQ(r1->revision(), 1);
  EXPECT_TRUE(NearPoint(r1->Lookup("world", "a")->X_TS.translation(), Vector3(1, 0, 0)));
  EXPECT_FALSE(r1->Contains("b"));
  auto r2 = tree.SnapshotAt(2);
  ASSERT_TRUE(r2.ok());
  EXPECT_TRUE(NearPoint((*r2)->Lookup("world", "b")->X_TS.translation(), Vector3(2, 1, 0)));
  EXPECT_FALSE(tree.snapshot()->Contains("b"));
}

TEST(Snapshots, LastKRevisionsStayReadableOlderAreCompacted) {
  FrameTreeOptions options;
  options.retained_revisions = 4;
  FrameTree tree(options);
  for (int i = 1; i <= 10; ++i) {
    MustCommit(tree, Batch(Static("f", "", Translation(i, 0, 0))));
  }
  EXPECT_EQ(tree.oldest_retained_revision(), 7);
  for (int64_t r = 7; r <= 10; ++r) {
    auto snap = tree.SnapshotAt(r);
    ASSERT_TRUE(snap.ok()) << snap.status();
    EXPECT_EQ((*snap)->revision(), r);
    // Each reads its own value.
    EXPECT_TRUE(NearPoint((*snap)->GetFrame("f")->samples[0].X_PC.translation(),
                          Vector3(static_cast<double>(r), 0, 0)));
  }
  EXPECT_TRUE(HasCode(tree.SnapshotAt(6).status(), absl::StatusCode::kOutOfRange, "compacted"));
  EXPECT_TRUE(
      HasCode(tree.SnapshotAt(11).status(), absl::StatusCode::kOutOfRange, "not committed"));
}

TEST(Snapshots, DefaultRetentionIs64) {
  FrameTree tree;
  EXPECT_EQ(tree.options().retained_revisions, 64);
  for (int i = 1; i <= 70; ++i) MustCommit(tree, Batch(Static("f", "", Translation(i, 0, 0))));
  EXPECT_TRUE(tree.SnapshotAt(7).ok());
  EXPECT_FALSE(tree.SnapshotAt(6).ok());
}

TEST(Snapshots, ListAndGetFramesAreConsistent) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Static("b", "world", Translation(1, 0, 0)),
                         Static("a", "b", Translation(1, 0, 0)),
                         Static("other", "", RigidTransform::Identity())));
  auto all = tree.snapshot()->ListFrames();
  ASSERT_TRUE(all.ok());
  std::vector<std::string> names;
  for (const auto& r : *all) names.push_back(r.name);
  EXPECT_EQ(names, (std::vector<std::string>{"a", "b", "other", "world"}));
  auto sub = tree.snapshot()->ListFrames("b");
  ASSERT_TRUE(sub.ok());
  ASSERT_EQ(sub->size(), 2u);
  EXPECT_EQ((*sub)[0].name, "a");
  EXPECT_EQ((*sub)[0].parent, "b");
  EXPECT_EQ((*sub)[0].depth, 2);
  EXPECT_TRUE(HasCode(tree.snapshot()->ListFrames("zzz").status(), absl::StatusCode::kNotFound));
  EXPECT_TRUE(
      HasCode(tree.snapshot()->GetFrame("zzz").status(), absl::StatusCode::kNotFound, "'zzz'"));
}

TEST(ChangeFeed, EveryRevisionIsAnOrderedEventWithNoGap) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity())));
  MustCommit(tree, Batch(Static("a", "world", Translation(1, 0, 0)),
                         Static("b", "world", Translation(1, 0, 0))));
  MustCommit(tree, Batch(Static("a", "world", Translation(2, 0, 0)), DeleteFrame{"b", false}));
  auto events = tree.ChangesSince(0);
  ASSERT_TRUE(events.ok());
  ASSERT_EQ(events->size(), 3u);
  for (std::size_t i = 0; i < events->size(); ++i) EXPECT_EQ((*events)[i]->revision, i + 1);
  const auto& last = (*events)[2]->changes;
  ASSERT_EQ(last.size(), 2u);
  EXPECT_EQ(last[0].frame, "a");
  EXPECT_EQ(last[0].kind, ChangeKind::kUpdated);
  EXPECT_EQ(last[0].parent, "world");
  EXPECT_EQ(last[1].frame, "b");
  EXPECT_EQ(last[1].kind, ChangeKind::kDeleted);
  auto tail = tree.ChangesSince(2);
  ASSERT_TRUE(tail.ok());
  ASSERT_EQ(tail->size(), 1u);
  EXPECT_EQ((*tail)[0]->revision, 3);
  EXPECT_TRUE(tree.ChangesSince(3)->empty());
  EXPECT_TRUE(HasCode(tree.ChangesSince(4).status(), absl::StatusCode::kOutOfRange));
  EXPECT_EQ(tree.snapshot()->event()->revision, 3);
}

TEST(ChangeFeed, CompactedRevisionsAreOutOfRange) {
  FrameTreeOptions options;
  options.retained_revisions = 3;
  FrameTree tree(options);
  for (int i = 1; i <= 5; ++i) MustCommit(tree, Batch(Static("f", "", Translation(i, 0, 0))));
  // Snapshots 3, 4, 5 are retained, so the feed holds events 3..5: resuming after 2 works.
  auto ok = tree.ChangesSince(2);
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(ok->size(), 3u);
  EXPECT_TRUE(HasCode(tree.ChangesSince(1).status(), absl::StatusCode::kOutOfRange, "compacted"));
}

TEST(ChangeFeed, AwaitRevisionWakesOnCommit) {
  FrameTree tree;
  EXPECT_EQ(tree.AwaitRevisionAfter(0, absl::Now() + absl::Milliseconds(10)), 0);
  std::thread writer([&tree] {
    absl::SleepFor(absl::Milliseconds(20));
    MustCommit(tree, Batch(Static("f", "", RigidTransform::Identity())));
  });
  const absl::Time start = absl::Now();
  EXPECT_EQ(tree.AwaitRevisionAfter(0, start + absl::Seconds(30)), 1);
  // Woken by the commit, not by the deadline (which would also see revision 1).
  EXPECT_LT(absl::Now() - start, absl::Seconds(10));
  writer.join();
}

TEST(PairWatch, FiresOnPathEdgesAndPathChangesOnly) {
  FakeClock clock;
  FrameTreeOptions options;
  options.clock = clock.AsFunction();
  FrameTree tree(options);
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Static("a", "world", Translation(1, 0, 0)),
                         Static("b", "a", Translation(1, 0, 0)),
                         Static("c", "world", Translation(1, 0, 0)),
                         Static("off", "world", Translation(1, 0, 0))));
  PairWatch watch("c", "b");
  EXPECT_TRUE(watch.Changed(*tree.snapshot()));   // first look
  EXPECT_FALSE(watch.Changed(*tree.snapshot()));  // nothing new
  MustCommit(tree, Batch(Static("off", "world", Translation(2, 0, 0))));
  EXPECT_FALSE(watch.Changed(*tree.snapshot()));  // off the path
  MustCommit(tree, Batch(Static("world", "", Translation(5, 0, 0))));
  EXPECT_FALSE(watch.Changed(*tree.snapshot()));  // above the common ancestor
  MustCommit(tree, Batch(Static("a", "world", Translation(3, 0, 0))));
  EXPECT_TRUE(watch.Changed(*tree.snapshot()));  // an edge on the path
  MustCommit(tree, Batch(Static("b", "c", Translation(1, 0, 0))));
  EXPECT_TRUE(watch.Changed(*tree.snapshot()));  // re-parented: the path itself changed
  MustCommit(tree, Batch(DeleteFrame{"b", false}));
  EXPECT_TRUE(watch.Changed(*tree.snapshot()));  // gone
  EXPECT_FALSE(watch.Changed(*tree.snapshot()));
}

// Builds a tree through several kinds of writes, including an expiry.
void WriteHistory(FrameTree& tree, FakeClock& clock) {
  clock.now = 100 * kSec;
  PutFrame robot = Dynamic("robot", "world", {{99 * kSec, Translation(1, 0, 0)}});
  robot.ttl_ns = 10 * kSec;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()), robot,
                         Dynamic("arm", "world", {})));
  clock.now = 101 * kSec;
  PutFrame unstamped = Dynamic("arm", "world", {});
  unstamped.poses.push_back(PoseInput{std::nullopt, RotZ(0.5)});
  MustCommit(tree, Batch(unstamped, Static("tool", "arm", Translation(0, 0, 1))));
  clock.now = 102 * kSec;
  MustCommit(tree, Batch(MoveFrame{"arm", RotZ(0.25), MoveFrame::Side::kInFrame, std::nullopt}));
  ASSERT_TRUE(tree.ExpireStale(120 * kSec).ok());
  clock.now = 121 * kSec;
  MustCommit(tree, Batch(Static("robot", "world", Translation(7, 0, 0))));
}

TEST(Replay, PersistedEventsRebuildTheSameTree) {
  FakeClock clock;
  FrameTreeOptions options;
  options.clock = clock.AsFunction();
  FrameTree original(options);
  WriteHistory(original, clock);
  ASSERT_EQ(original.revision(), 5);
  auto events = original.ChangesSince(0);
  ASSERT_TRUE(events.ok());
  // A different clock: the recorded commit times must be used, not this one.
  FrameTreeOptions other;
  other.clock = [] { return TimeNs{-1}; };
  FrameTree copy(other);
  for (const auto& e : *events) {
    // Through a value copy, as a store would deserialise it.
    ChangeEvent stored = *e;
    ASSERT_TRUE(copy.Replay(stored).ok());
  }
  EXPECT_EQ(copy.revision(), 5);
  for (const char* f : {"world", "robot", "arm", "tool"}) {
    auto a = original.snapshot()->GetFrame(f);
    auto b = copy.snapshot()->GetFrame(f);
    ASSERT_TRUE(a.ok() && b.ok()) << f;
    EXPECT_EQ(a->parent, b->parent);
    ASSERT_EQ(a->samples.size(), b->samples.size()) << f;
    for (std::size_t i = 0; i < a->samples.size(); ++i) {
      EXPECT_EQ(a->samples[i].stamp_ns, b->samples[i].stamp_ns);
      EXPECT_TRUE(Near(a->samples[i].X_PC, b->samples[i].X_PC, 1e-15));
    }
    EXPECT_EQ(a->modified_revision, b->modified_revision);
    EXPECT_EQ(a->last_arrival_ns, b->last_arrival_ns);
  }
  EXPECT_EQ(copy.ChangesSince(3).value()[0]->source, EventSource::kExpiry);
  // Gaps are refused.
  ChangeEvent future = *(*events)[0];
  future.revision = 9;
  EXPECT_TRUE(HasCode(copy.Replay(future), absl::StatusCode::kFailedPrecondition, "replay"));
}

TEST(Restore, FromExportedRecords) {
  FakeClock clock;
  FrameTreeOptions options;
  options.clock = clock.AsFunction();
  FrameTree original(options);
  WriteHistory(original, clock);
  auto records = original.snapshot()->ListFrames("", /*with_samples=*/true);
  ASSERT_TRUE(records.ok());
  std::reverse(records->begin(), records->end());  // any order
  auto restored = FrameTree::Restore(options, original.revision(),
                                     original.snapshot()->commit_time_ns(), *records);
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_EQ((*restored)->revision(), original.revision());
  auto want = original.snapshot()->Lookup("tool", "robot");
  auto got = (*restored)->snapshot()->Lookup("tool", "robot");
  ASSERT_TRUE(want.ok() && got.ok());
  EXPECT_TRUE(Near(got->X_TS, want->X_TS, 1e-15));
  EXPECT_TRUE((*restored)->ChangesSince(original.revision())->empty());
  // Writes continue from there.
  EXPECT_EQ(MustCommit(**restored, Batch(Static("new", "world", Translation(1, 0, 0)))),
            original.revision() + 1);
  // Inconsistent records.
  std::vector<FrameRecord> orphan(1);
  orphan[0].name = "x";
  orphan[0].parent = "missing";
  orphan[0].samples.push_back(Sample{});
  EXPECT_TRUE(HasCode(FrameTree::Restore(options, 1, 0, orphan).status(),
                      absl::StatusCode::kNotFound, "'missing'"));
}

}  // namespace
}  // namespace frametree
