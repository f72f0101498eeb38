// Replay of persisted events (with and without revision gaps), restore and reset
// (restore_replay.cc).
#include <algorithm>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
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
using testing::Batch;
using testing::Dynamic;
using testing::FakeClock;
using testing::HasCode;
using testing::MustCommit;
using testing::Near;
using testing::RotZ;
using testing::Static;
using testing::Translation;

constexpr TimeNs kSec = 1'000'000'000;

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

// A static frame's record as a store keeps it: one sample at stamp 0.
FrameRecord StaticRecord(std::string name, std::string parent, double x) {
  FrameRecord r;
  r.name = std::move(name);
  r.parent = std::move(parent);
  r.samples.push_back(Sample{0, Translation(x, 0, 0)});
  r.modified_revision = 1;
  return r;
}

// A deep chain (c0 under world, c1 under c0, ...) and a wide forest (groups under world with
// leaves), given children first and then shuffled: every frame is restored under its parent,
// child counts and depths are right, and the tree takes writes and deletes afterwards.
TEST(Restore, ChildrenBeforeParentsDeepAndWide) {
  std::vector<FrameRecord> records;
  records.push_back(StaticRecord("world", "", 0));
  constexpr int kChain = 3000;
  for (int i = 0; i < kChain; ++i) {
    records.push_back(
        StaticRecord(absl::StrCat("c", i), i == 0 ? "world" : absl::StrCat("c", i - 1), 1));
  }
  constexpr int kGroups = 300, kLeaves = 99;
  for (int g = 0; g < kGroups; ++g) {
    records.push_back(StaticRecord(absl::StrCat("g", g), "world", g));
    for (int l = 0; l < kLeaves; ++l) {
      records.push_back(StaticRecord(absl::StrCat("g", g, "_l", l), absl::StrCat("g", g), 0.5));
    }
  }
  const int32_t total = static_cast<int32_t>(records.size());
  for (bool shuffle : {false, true}) {
    SCOPED_TRACE(shuffle ? "shuffled" : "children first");
    std::vector<FrameRecord> input = records;
    std::reverse(input.begin(), input.end());
    if (shuffle) std::shuffle(input.begin(), input.end(), std::mt19937(27));
    auto restored = FrameTree::Restore({}, 7, 1000, input);
    ASSERT_TRUE(restored.ok()) << restored.status();
    FrameTree& tree = **restored;
    std::shared_ptr<const Snapshot> snap = tree.snapshot();
    EXPECT_EQ(snap->frame_count(), total);
    auto tip = snap->GetFrame(absl::StrCat("c", kChain - 1));
    ASSERT_TRUE(tip.ok()) << tip.status();
    EXPECT_EQ(tip->depth, kChain);
    EXPECT_EQ(tip->parent, absl::StrCat("c", kChain - 2));
    auto X_WT = snap->Lookup("world", absl::StrCat("c", kChain - 1));
    ASSERT_TRUE(X_WT.ok()) << X_WT.status();
    EXPECT_TRUE(Near(X_WT->X_TS, Translation(kChain, 0, 0), 1e-9));
    auto listed = snap->ListFrames();
    ASSERT_TRUE(listed.ok());
    ASSERT_EQ(listed->size(), records.size());
    for (const FrameRecord& r : *listed) {
      const bool group = r.name[0] == 'g' && r.name.find('_') == std::string::npos;
      if (group) {
        EXPECT_EQ(r.child_count, kLeaves) << r.name;
        EXPECT_EQ(r.parent, "world");
      } else if (r.name == "world") {
        EXPECT_EQ(r.child_count, kGroups + 1);
      } else if (r.name[0] == 'g') {
        EXPECT_EQ(r.depth, 2) << r.name;
        EXPECT_EQ(r.parent, r.name.substr(0, r.name.find('_'))) << r.name;
      }
    }
    // The restored structures take writes: a recursive delete removes exactly one group.
    ASSERT_EQ(MustCommit(tree, Batch(DeleteFrame{"g17", /*recursive=*/true})), 8);
    EXPECT_EQ(tree.snapshot()->frame_count(), total - 1 - kLeaves);
    EXPECT_FALSE(tree.snapshot()->Contains("g17_l5"));
    EXPECT_TRUE(tree.snapshot()->Contains("g18_l5"));
    MustCommit(tree, Batch(Static("new", "c5", Translation(0, 1, 0))));
    EXPECT_EQ(tree.snapshot()->GetFrame("new")->depth, 7);
  }
}

// Inconsistent records are refused, naming a frame: parents forming a cycle (a frame its
// own parent, a loop of two, frames under a loop) are FAILED_PRECONDITION, a parent that no
// record names is NOT_FOUND (also when it comes after thousands of good records), and a name
// given twice is INVALID_ARGUMENT.
TEST(Restore, CyclesMissingParentsAndDuplicatesAreRefused) {
  std::vector<FrameRecord> good;
  good.push_back(StaticRecord("world", "", 0));
  for (int i = 0; i < 5000; ++i) good.push_back(StaticRecord(absl::StrCat("f", i), "world", i));
  auto refused = [&](std::vector<FrameRecord> extra) {
    std::vector<FrameRecord> input = good;
    input.insert(input.end(), extra.begin(), extra.end());
    return FrameTree::Restore({}, 3, 0, input).status();
  };
  EXPECT_TRUE(HasCode(refused({StaticRecord("self", "self", 0)}),
                      absl::StatusCode::kFailedPrecondition, "cycle (e.g. frame 'self')"));
  EXPECT_TRUE(HasCode(refused({StaticRecord("under", "a", 0), StaticRecord("a", "b", 0),
                               StaticRecord("b", "a", 0)}),
                      absl::StatusCode::kFailedPrecondition, "cycle (e.g. frame 'under')"));
  EXPECT_TRUE(HasCode(
      refused({StaticRecord("a", "b", 0), StaticRecord("b", "c", 0), StaticRecord("c", "a", 0)}),
      absl::StatusCode::kFailedPrecondition, "cycle (e.g. frame 'a')"));
  EXPECT_TRUE(HasCode(refused({StaticRecord("lost", "nowhere", 0)}), absl::StatusCode::kNotFound,
                      "parent 'nowhere' of frame 'lost' is not among the records"));
  EXPECT_TRUE(HasCode(refused({StaticRecord("f7", "world", 0)}), absl::StatusCode::kInvalidArgument,
                      "frame 'f7' appears twice"));
  // Parents given after their children are no error.
  EXPECT_TRUE(refused({StaticRecord("z2", "z1", 0), StaticRecord("z1", "f3", 0)}).ok());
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
