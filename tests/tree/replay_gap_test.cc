// Replay at larger revisions (a replicated store's numbering, e.g. etcd's) and Reset: the
// snapshot in effect at a revision in a gap, the change feed across gaps, and an in-place
// reload.
#include "frametree/core/frame_tree.h"
#include "gtest/gtest.h"
#include "tree_test_util.h"

namespace frametree {
namespace {
using namespace frametree::testing;  // NOLINT

ChangeEvent EventAt(int64_t revision, WriteBatch batch) {
  ChangeEvent e;
  e.revision = revision;
  e.commit_time_ns = 1000 + revision;
  e.authority = batch.authority;
  e.batch = std::move(batch);
  return e;
}

TEST(ReplayGap, RevisionsWithGapsAreReadableAndFollowable) {
  FrameTree tree;
  EXPECT_TRUE(HasCode(tree.Replay(EventAt(5, Batch(Static("world", "", Translation(0, 0, 0))))),
                      absl::StatusCode::kFailedPrecondition));  // gaps need allow_gap
  ASSERT_TRUE(tree.Replay(EventAt(5, Batch(Static("world", "", Translation(0, 0, 0)))), true).ok());
  ASSERT_TRUE(
      tree.Replay(EventAt(9, Batch(Static("a", "world", Translation(1, 0, 0)))), true).ok());
  ASSERT_TRUE(
      tree.Replay(EventAt(10, Batch(Static("b", "world", Translation(2, 0, 0)))), true).ok());
  EXPECT_EQ(tree.revision(), 10);
  EXPECT_EQ(tree.snapshot()->GetFrame("a")->modified_revision, 9);
  // Not again, nor older.
  EXPECT_TRUE(
      HasCode(tree.Replay(EventAt(10, Batch(Static("c", "world", Translation(0, 0, 0)))), true),
              absl::StatusCode::kFailedPrecondition));
  // A revision inside a gap reads the last snapshot at or before it.
  EXPECT_EQ(tree.SnapshotAt(7).value()->revision(), 5);
  EXPECT_FALSE(tree.SnapshotAt(7).value()->Contains("a"));
  EXPECT_EQ(tree.SnapshotAt(9).value()->revision(), 9);
  EXPECT_EQ(tree.SnapshotAt(0).value()->revision(), 0);
  EXPECT_EQ(tree.SnapshotAt(11).status().code(), absl::StatusCode::kOutOfRange);
  // The change feed skips the numbers no event has.
  auto after3 = tree.ChangesSince(3);
  ASSERT_TRUE(after3.ok()) << after3.status();
  ASSERT_EQ(after3->size(), 3u);
  EXPECT_EQ((*after3)[0]->revision, 5);
  auto after6 = tree.ChangesSince(6);
  ASSERT_TRUE(after6.ok());
  ASSERT_EQ(after6->size(), 2u);
  EXPECT_EQ((*after6)[0]->revision, 9);
  EXPECT_EQ((*after6)[1]->revision, 10);
  EXPECT_TRUE(tree.ChangesSince(10).value().empty());
}

TEST(ReplayGap, CompactedGapsAreOutOfRange) {
  FrameTreeOptions options;
  options.retained_revisions = 2;
  FrameTree tree(options);
  ASSERT_TRUE(tree.Replay(EventAt(3, Batch(Static("world", "", Translation(0, 0, 0)))), true).ok());
  ASSERT_TRUE(
      tree.Replay(EventAt(8, Batch(Static("a", "world", Translation(1, 0, 0)))), true).ok());
  ASSERT_TRUE(
      tree.Replay(EventAt(20, Batch(Static("b", "world", Translation(2, 0, 0)))), true).ok());
  // Retained: 8 and 20. Revision 3's event is gone, so "after 2" cannot be answered.
  EXPECT_EQ(tree.ChangesSince(2).status().code(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(tree.ChangesSince(8).value().size(), 1u);
  EXPECT_EQ(tree.ChangesSince(12).value().size(), 1u);
  EXPECT_EQ(tree.SnapshotAt(5).status().code(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(tree.SnapshotAt(15).value()->revision(), 8);
}

TEST(ReplayGap, ResetReplacesTheTreeInPlace) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", Translation(0, 0, 0))));
  MustCommit(tree, Batch(Static("old", "world", Translation(1, 0, 0))));
  FrameRecord world;
  world.name = "world";
  world.samples.push_back(Sample{0, Translation(0, 0, 0)});
  FrameRecord fresh;
  fresh.name = "fresh";
  fresh.parent = "world";
  fresh.samples.push_back(Sample{0, Translation(5, 0, 0)});
  ASSERT_TRUE(tree.Reset(40, 123, {fresh, world}).ok());
  EXPECT_EQ(tree.revision(), 40);
  EXPECT_FALSE(tree.snapshot()->Contains("old"));
  EXPECT_TRUE(tree.snapshot()->Contains("fresh"));
  EXPECT_EQ(tree.oldest_retained_revision(), 40);
  EXPECT_EQ(tree.ChangesSince(2).status().code(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(tree.SnapshotAt(2).status().code(), absl::StatusCode::kOutOfRange);
  // And it goes on from there.
  ASSERT_TRUE(
      tree.Replay(EventAt(45, Batch(Static("next", "fresh", Translation(1, 0, 0)))), true).ok());
  EXPECT_EQ(tree.ChangesSince(40).value().size(), 1u);
  // Inconsistent records are refused and leave the tree as it was.
  FrameRecord orphan;
  orphan.name = "orphan";
  orphan.parent = "nobody";
  EXPECT_EQ(tree.Reset(50, 1, {orphan}).code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(tree.revision(), 45);
}

}  // namespace
}  // namespace frametree
