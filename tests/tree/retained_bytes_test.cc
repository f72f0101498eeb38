// The byte bound of retention (FrameTreeOptions::retained_bytes): the oldest revisions go when
// the older ones pin more than the bound, the newest always stays, the count bound still
// holds, and the estimate follows the heap the dropped revisions free.
#include <malloc.h>

#include <cstdint>
#include <functional>
#include <string>

#include "absl/strings/str_cat.h"
#include "frametree/core/frame_tree.h"
#include "gtest/gtest.h"
#include "tree_test_util.h"

namespace frametree {
namespace {

using testing::Batch;
using testing::HasCode;
using testing::MustCommit;
using testing::Static;
using testing::Translation;

// A name past the small-string buffer, so the event and the name index hold heap strings.
std::string LongName(int i) { return absl::StrCat("robot_arm_segment_", i); }

// One batch creating frames [from, to) under "world" (with "world" when from is 0).
WriteBatch Create(int from, int to) {
  WriteBatch b;
  if (from == 0) b.ops.push_back(Static("world", "", Translation(0, 0, 0)));
  for (int i = from; i < to; ++i) {
    b.ops.push_back(Static(LongName(i), "world", Translation(i, 0, 0)));
  }
  b.authority = "test";
  return b;
}

// One batch replacing the pose of every frame in [from, to).
WriteBatch Move(int from, int to, double x) {
  WriteBatch b;
  for (int i = from; i < to; ++i)
    b.ops.push_back(Static(LongName(i), "world", Translation(x, i, 0)));
  b.authority = "test";
  return b;
}

int64_t SmallWrite(FrameTree& tree, double x) {
  return MustCommit(tree, Batch(Static("world", "", Translation(x, 0, 0))));
}

TEST(RetainedBytes, ABigRevisionIsDroppedOnceOlderThanTheNewest) {
  FrameTreeOptions options;
  options.retained_bytes = 256 << 10;
  FrameTree tree(options);
  SmallWrite(tree, 0);                                  // revision 1
  for (int i = 0; i < 5; ++i) SmallWrite(tree, i + 1);  // 2..6
  // A batch whose event alone (5,000 operations and changes) is well over 256 KiB.
  const int64_t big = MustCommit(tree, Create(1, 5000));
  // Newest: kept, and the small revisions before it too (the newest's own event is not
  // counted, it is never dropped).
  EXPECT_EQ(tree.revision(), big);
  EXPECT_EQ(tree.oldest_retained_revision(), 0);
  EXPECT_EQ(tree.retained_count(), big + 1);
  EXPECT_LE(tree.retained_bytes(), options.retained_bytes);
  // One small write later the big revision pins its event: it and everything older go.
  SmallWrite(tree, 7);
  EXPECT_EQ(tree.oldest_retained_revision(), big + 1);
  EXPECT_EQ(tree.retained_count(), 1);
  EXPECT_LE(tree.retained_bytes(), options.retained_bytes);
  // Small writes fill the window again.
  for (int i = 0; i < 10; ++i) SmallWrite(tree, 8 + i);
  EXPECT_EQ(tree.retained_count(), 11);
  EXPECT_EQ(tree.oldest_retained_revision(), big + 1);
}

TEST(RetainedBytes, TheNewestIsAlwaysKept) {
  FrameTreeOptions options;
  options.retained_bytes = 1;  // every older revision pins more than this
  FrameTree tree(options);
  MustCommit(tree, Create(0, 3000));
  for (int i = 0; i < 5; ++i) {
    const int64_t r = MustCommit(tree, Move(0, 3000, i));
    EXPECT_EQ(tree.retained_count(), 1);
    EXPECT_EQ(tree.oldest_retained_revision(), r);
    absl::StatusOr<std::shared_ptr<const Snapshot>> newest = tree.SnapshotAt(r);
    ASSERT_TRUE(newest.ok()) << newest.status();
    absl::StatusOr<FrameRecord> f = (*newest)->GetFrame(LongName(2999));
    ASSERT_TRUE(f.ok()) << f.status();
    EXPECT_EQ(f->samples.at(0).X_PC.translation().x, i);
    EXPECT_EQ(tree.retained_bytes(), 0);
  }
}

TEST(RetainedBytes, DroppedRevisionsAreOutOfRangeForReadsAndTheChangeFeed) {
  FrameTreeOptions options;
  options.retained_bytes = 64 << 10;
  FrameTree tree(options);
  const int64_t big = MustCommit(tree, Create(0, 2000));
  const int64_t after = SmallWrite(tree, 1);
  ASSERT_EQ(tree.oldest_retained_revision(), after);
  EXPECT_TRUE(HasCode(tree.SnapshotAt(big).status(), absl::StatusCode::kOutOfRange,
                      "fewer when the older ones pin more than 65536 bytes"));
  EXPECT_TRUE(HasCode(tree.SnapshotAt(big).status(), absl::StatusCode::kOutOfRange, "compacted"));
  // Resuming the feed after a revision older than the window: OUT_OF_RANGE (re-list).
  EXPECT_TRUE(
      HasCode(tree.ChangesSince(big - 1).status(), absl::StatusCode::kOutOfRange, "compacted"));
  // Resuming from the oldest retained revision's predecessor still works: its event is kept.
  absl::StatusOr<std::vector<std::shared_ptr<const ChangeEvent>>> feed = tree.ChangesSince(big);
  ASSERT_TRUE(feed.ok()) << feed.status();
  ASSERT_EQ(feed->size(), 1u);
  EXPECT_EQ((*feed)[0]->revision, after);
}

TEST(RetainedBytes, SmallWritesKeepEveryRevisionTheCountAllows) {
  FrameTree tree;  // the defaults: 64 revisions, kDefaultRetainedBytes
  EXPECT_EQ(tree.options().retained_bytes, kDefaultRetainedBytes);
  for (int from = 0; from < 20000; from += 5000) MustCommit(tree, Create(from, from + 5000));
  // One-frame writes of every kind: a pose, a new frame, a deletion.
  for (int i = 0; i < 100; ++i) {
    MustCommit(tree, Move(i, i + 1, -i));
    MustCommit(tree, Create(20000 + i, 20001 + i));
    MustCommit(tree, Batch(DeleteFrame{LongName(20000 + i), false}));
  }
  EXPECT_EQ(tree.retained_count(), 64);
  EXPECT_EQ(tree.oldest_retained_revision(), tree.revision() - 63);
  EXPECT_GT(tree.retained_bytes(), 0);
  EXPECT_LE(tree.retained_bytes(), kDefaultRetainedBytes / 4);
}

TEST(RetainedBytes, TheCountBoundStillHolds) {
  FrameTreeOptions options;
  options.retained_revisions = 4;
  options.retained_bytes = int64_t{1} << 40;
  FrameTree tree(options);
  for (int i = 0; i < 6; ++i) MustCommit(tree, Create(i * 1000, (i + 1) * 1000));
  EXPECT_EQ(tree.retained_count(), 4);
  EXPECT_EQ(tree.oldest_retained_revision(), 3);
  // 0 turns the byte bound off: only the count drops revisions.
  options.retained_bytes = 0;
  FrameTree unbounded(options);
  for (int i = 0; i < 6; ++i) MustCommit(unbounded, Create(i * 1000, (i + 1) * 1000));
  EXPECT_EQ(unbounded.retained_count(), 4);
  EXPECT_GT(unbounded.retained_bytes(), 3 * 1000 * 100);  // three events of 1,000 operations
}

#if defined(__SANITIZE_ADDRESS__)
#define FRAMETREE_HEAP_STATS 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define FRAMETREE_HEAP_STATS 0
#endif
#endif
#ifndef FRAMETREE_HEAP_STATS
#define FRAMETREE_HEAP_STATS 1
#endif

// Bytes malloc has handed out and not had back: from its arenas and mmapped (an array past
// the mmap threshold, such as a big batch's operations).
int64_t HeapInUse() {
  const struct mallinfo2 m = mallinfo2();
  return static_cast<int64_t>(m.uordblks + m.hblkhd);
}

// The estimate against the heap: dropping a revision frees about what retained_bytes said it
// pinned, for each part on its own: an event, replaced nodes with their static poses, and
// replaced name shards.
TEST(RetainedBytes, TheEstimateFollowsTheHeapADroppedRevisionFrees) {
  if (!FRAMETREE_HEAP_STATS) {
    GTEST_SKIP() << "a sanitizer's allocator does not keep glibc's mallinfo2 statistics";
  }
  const auto tiny = [] { return Batch(Static("world", "", Translation(1, 0, 0))); };
  struct Case {
    const char* what;
    // The revision to be dropped, and the one after it (which may replace parts of it).
    std::function<WriteBatch()> dropped, next;
  };
  const Case cases[] = {
      {"its event", [] { return Create(4000, 8000); }, tiny},
      {"nodes and poses the next write replaced", tiny, [] { return Move(0, 4000, 9); }},
      {"name shards the next write replaced", tiny, [] { return Create(4000, 8000); }},
  };
  for (const Case& c : cases) {
    FrameTreeOptions options;
    options.retained_revisions = 2;
    options.retained_bytes = 0;
    FrameTree tree(options);
    MustCommit(tree, Create(0, 4000));
    const int64_t dropped = MustCommit(tree, c.dropped());
    MustCommit(tree, c.next());
    ASSERT_EQ(tree.oldest_retained_revision(), dropped);
    // What `dropped` pins: its event and what `next` replaced of it. The small write that
    // drops it allocates a few KiB.
    const int64_t pinned = tree.retained_bytes();
    const int64_t before = HeapInUse();
    SmallWrite(tree, 1);
    ASSERT_EQ(tree.oldest_retained_revision(), dropped + 1);
    const int64_t freed = before - HeapInUse();
    EXPECT_GT(pinned, 100 * 1000) << c.what;
    EXPECT_GT(freed, pinned * 4 / 5) << c.what << ": estimated " << pinned;
    EXPECT_LT(freed, pinned * 5 / 4) << c.what << ": estimated " << pinned;
  }
}

}  // namespace
}  // namespace frametree
