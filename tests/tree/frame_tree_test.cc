// The tree's published snapshots and its change feed (frame_tree.cc).
#include "frametree/core/frame_tree.h"

#include <string>
#include <thread>
#include <vector>

#include "absl/time/clock.h"
#include "gtest/gtest.h"
#include "tree_test_util.h"

namespace frametree {
namespace {

using testing::Batch;
using testing::HasCode;
using testing::MustCommit;
using testing::NearPoint;
using testing::Static;
using testing::Translation;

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

}  // namespace
}  // namespace frametree
