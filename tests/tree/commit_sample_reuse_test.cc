// CommitSample's cached frame check and its reuse of events and snapshots (commit_sample.cc).
#include <atomic>
#include <cstring>
#include <map>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "commit_sample_test_util.h"
#include "frametree/core/frame_tree.h"
#include "gtest/gtest.h"
#include "tree_test_util.h"

namespace frametree {
namespace {

using testing::Batch;
using testing::Dynamic;
using testing::FakeClock;
using testing::HasCode;
using testing::kMs;
using testing::MustCommit;
using testing::MustCommitSample;
using testing::Near;
using testing::Pose;
using testing::Same;
using testing::SameRecord;
using testing::Seeded;
using testing::Static;
using testing::Translation;

// The cached frame check notices every structural change: another parent (a re-parent, which
// clears the history), a retype, a deleted and re-created frame (with an id reused by another
// frame), a re-parent of the prepared frame by someone else, and a Reset.
TEST(CommitSample, TheCacheSeesStructuralChanges) {
  FakeClock clock;
  FrameTreeOptions options;
  options.clock = clock.AsFunction();
  FrameTree tree(options);
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Static("table", "world", Translation(1, 0, 0)),
                         Seeded("cup", "world", 100, -98 * kMs, kMs)));  // newest: 1 ms
  PreparedSample on_world("cup", "world", "test");
  PreparedSample on_table("cup", "table", "test");
  MustCommitSample(tree, on_world, PoseInput{2 * kMs, Pose(2)});
  EXPECT_EQ(tree.fast_path_revisions(), 1);
  const FrameId on_world_id = tree.snapshot()->Find("cup");
  // Another parent: a re-parent, history cleared to this sample.
  MustCommitSample(tree, on_table, PoseInput{3 * kMs, Pose(3)});
  auto rec = tree.snapshot()->GetFrame("cup");
  EXPECT_EQ(rec->parent, "table");
  EXPECT_EQ(rec->samples.size(), 1u);
  // The old PreparedSample now re-parents back (its cache is stale: the parent differs).
  MustCommitSample(tree, on_world, PoseInput{4 * kMs, Pose(4)});
  EXPECT_EQ(tree.snapshot()->GetFrame("cup")->parent, "world");
  EXPECT_EQ(tree.snapshot()->GetFrame("cup")->samples.size(), 1u);
  EXPECT_EQ(tree.fast_path_revisions(), 1);
  // Retyped to static by someone else, then the sample makes it dynamic again (cleared).
  MustCommit(tree, Batch(Static("cup", "world", Translation(0, 1, 0))));
  MustCommitSample(tree, on_world, PoseInput{5 * kMs, Pose(5)});
  rec = tree.snapshot()->GetFrame("cup");
  EXPECT_EQ(rec->kind, FrameKind::kDynamic);
  EXPECT_EQ(rec->samples.size(), 1u);
  // Deleted; its id goes to a new frame "mug" under world, with room in its buffer (a stale
  // cache would append cup's sample to mug in place); then "cup" is re-created under world.
  MustCommit(tree, Batch(DeleteFrame{"cup", false}));
  WriteBatch mug = Batch(Seeded("mug", "world", 40, -40 * kMs, kMs));
  mug.authority = "test";  // as cup's: only the frame's identity tells them apart
  MustCommit(tree, std::move(mug));
  ASSERT_EQ(tree.snapshot()->Find("mug"), on_world_id);  // the id was reused
  const int64_t mug_modified = tree.snapshot()->GetFrame("mug")->modified_revision;
  MustCommitSample(tree, on_world, PoseInput{6 * kMs, Pose(6)});  // creates cup again
  EXPECT_EQ(tree.snapshot()->GetFrame("mug")->samples.size(), 40u);
  EXPECT_EQ(tree.snapshot()->GetFrame("mug")->modified_revision, mug_modified);
  EXPECT_EQ(tree.snapshot()->GetFrame("cup")->samples.size(), 1u);
  // Its one-sample buffer is full: 7 ms grows it (general writer), 8 ms goes in place.
  const int64_t before = tree.fast_path_revisions();
  MustCommitSample(tree, on_world, PoseInput{7 * kMs, Pose(7)});
  MustCommitSample(tree, on_world, PoseInput{8 * kMs, Pose(8)});
  EXPECT_EQ(tree.fast_path_revisions(), before + 1);
  EXPECT_EQ(tree.snapshot()->GetFrame("cup")->samples.size(), 3u);
  // The parent deleted (recursively, with cup) and re-created: found again by name.
  MustCommit(tree, Batch(DeleteFrame{"world", true}));
  MustCommit(tree, Batch(Static("world", "", Translation(0, 0, 1))));
  MustCommitSample(tree, on_world, PoseInput{9 * kMs, Pose(9)});
  rec = tree.snapshot()->GetFrame("cup");
  ASSERT_TRUE(rec.ok());
  EXPECT_EQ(rec->parent, "world");
  EXPECT_EQ(rec->samples.size(), 1u);
  // A Reset to other records: the cache is checked against the new tree.
  FrameRecord world;
  world.name = "world";
  world.samples.push_back(Sample{0, RigidTransform::Identity()});
  FrameRecord cup;
  cup.name = "cup";
  cup.parent = "world";
  cup.kind = FrameKind::kDynamic;
  cup.authority = "someone";
  cup.samples = {Sample{kMs, Pose(1)}, Sample{2 * kMs, Pose(2)}};
  ASSERT_TRUE(tree.Reset(100, clock.now, {world, cup}).ok());
  const int64_t r = MustCommitSample(tree, on_world, PoseInput{10 * kMs, Pose(10)});
  EXPECT_EQ(r, 101);
  rec = tree.snapshot()->GetFrame("cup");
  EXPECT_EQ(rec->authority, "test");  // the authority changed: the general path
  EXPECT_EQ(rec->samples.size(), 3u);
}

// Copies of a PreparedSample work alike; a moved-from one can be assigned to and used.
TEST(CommitSample, CopiesAndMovesWork) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Seeded("a", "world", 100, -98 * kMs, kMs),
                         Seeded("b", "world", 100, -98 * kMs, kMs)));  // newest: 1 ms
  PreparedSample a("a", "world", "test");
  PreparedSample copy = a;
  PreparedSample moved = std::move(a);
  MustCommitSample(tree, copy, PoseInput{2 * kMs, Pose(2)});
  MustCommitSample(tree, moved, PoseInput{3 * kMs, Pose(3)});
  a = PreparedSample("b", "world", "test");
  MustCommitSample(tree, a, PoseInput{4 * kMs, Pose(4)});
  EXPECT_EQ(tree.snapshot()->GetFrame("a")->samples.size(), 102u);
  EXPECT_EQ(tree.snapshot()->GetFrame("b")->samples.size(), 101u);
  EXPECT_EQ(tree.fast_path_revisions(), 3);
  std::vector<PreparedSample> writers;
  for (int i = 0; i < 10; ++i) writers.push_back(i % 2 == 0 ? copy : a);  // grows: moves
  for (int i = 0; i < 10; ++i)
    MustCommitSample(tree, writers[i], PoseInput{(5 + i) * kMs, Pose(i)});
  EXPECT_EQ(tree.snapshot()->GetFrame("a")->samples.size(), 107u);
  EXPECT_EQ(tree.snapshot()->GetFrame("b")->samples.size(), 106u);
  EXPECT_EQ(tree.fast_path_revisions(), 13);
}

// Every event in the feed names its own frame, parent and authority, although events are
// reused across PreparedSamples of different frames and authorities (a small K, so reuse
// starts early); replaying the feed rebuilds the tree.
TEST(CommitSample, ReusedEventsNameTheirOwnFrames) {
  FakeClock clock;
  FrameTreeOptions options;
  options.clock = clock.AsFunction();
  options.retained_revisions = 4;
  FrameTree tree(options);
  MustCommit(tree,
             Batch(Static("world", "", RigidTransform::Identity()),
                   Seeded("left_wheel_with_a_long_name_beyond_sso", "world", 100, -99 * kMs, kMs),
                   Seeded("r", "world", 100, -99 * kMs, kMs)));  // newest: 0 ms
  PreparedSample left("left_wheel_with_a_long_name_beyond_sso", "world", "test");
  PreparedSample right("r", "world", "test");
  PreparedSample right_other("r", "world", "the other authority, also long enough for the heap");
  std::vector<std::pair<std::string, std::string>> expected;  // frame, authority per revision
  std::unique_ptr<FrameTree> copy;
  {
    auto snap = tree.snapshot();
    auto restored = FrameTree::Restore(options, snap->revision(), snap->commit_time_ns(),
                                       *snap->ListFrames("", true));
    ASSERT_TRUE(restored.ok()) << restored.status();
    copy = std::move(*restored);
  }
  int64_t last = tree.revision();
  for (int i = 1; i <= 60; ++i) {
    clock.now += kMs;
    PreparedSample& p = i % 5 == 0 ? right_other : (i % 3 == 0 ? right : left);
    const int64_t r = MustCommitSample(tree, p, PoseInput{i * kMs, Pose(i)});
    expected.emplace_back(p.frame(), p.authority());
    auto events = tree.ChangesSince(last);
    ASSERT_TRUE(events.ok()) << events.status();
    ASSERT_EQ(events->size(), 1u);
    const ChangeEvent& e = *(*events)[0];
    EXPECT_EQ(e.revision, r);
    EXPECT_EQ(e.authority, p.authority());
    EXPECT_EQ(e.batch.authority, p.authority());
    ASSERT_EQ(e.changes.size(), 1u);
    EXPECT_EQ(e.changes[0].frame, p.frame());
    EXPECT_EQ(e.changes[0].parent, "world");
    ASSERT_EQ(e.batch.ops.size(), 1u);
    const PutFrame& put = std::get<PutFrame>(e.batch.ops[0]);
    EXPECT_EQ(put.name, p.frame());
    ASSERT_EQ(put.poses.size(), 1u);
    EXPECT_EQ(put.poses[0].stamp_ns, i * kMs);
    EXPECT_TRUE(Same(put.poses[0].X_PC, Pose(i)));
    ASSERT_TRUE(copy->Replay(e).ok());
    last = r;
  }
  // (Fewer than the 56 evicted: a change of authority takes the general writer, which leaves
  // spare snapshots unused, so some evicted ones are not kept.)
  EXPECT_GT(tree.recycled_events(), 20);
  for (const char* f : {"left_wheel_with_a_long_name_beyond_sso", "r"}) {
    EXPECT_TRUE(SameRecord(*copy->snapshot()->GetFrame(f), *tree.snapshot()->GetFrame(f)));
  }
}

// A reader that holds an event (or a snapshot) keeps it from being reused: what it holds
// never changes, however many commits follow.
TEST(CommitSample, HeldEventsAndSnapshotsAreNeverReused) {
  FrameTreeOptions options;
  options.retained_revisions = 2;
  FrameTree tree(options);
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Seeded("a", "world", 100, -99 * kMs, kMs)));  // newest: 0 ms
  PreparedSample p("a", "world", "test");
  const int64_t r = MustCommitSample(tree, p, PoseInput{kMs, Pose(1)});
  std::shared_ptr<const Snapshot> held = *tree.SnapshotAt(r);
  std::shared_ptr<const ChangeEvent> event = (*tree.ChangesSince(r - 1))[0];
  for (int i = 2; i < 50; ++i) MustCommitSample(tree, p, PoseInput{i * kMs, Pose(i)});
  EXPECT_EQ(held->revision(), r);
  EXPECT_EQ(event->revision, r);
  EXPECT_EQ(std::get<PutFrame>(event->batch.ops[0]).poses[0].stamp_ns, kMs);
  EXPECT_TRUE(Near(held->Lookup("world", "a")->X_TS, Pose(1)));
  EXPECT_EQ(held->GetFrame("a")->samples.size(), 101u);
  EXPECT_GT(tree.recycled_snapshots(), 40);
}

// Readers at retained revisions and change-feed readers while the writer commits samples:
// revision r reads x = r at its newest sample and nothing appended after it, and every event
// in the feed is that revision's. Run under FRAMETREE_TSAN too (reuse of snapshots and
// events that readers have just dropped).
TEST(CommitSample, ReadersWhileTheWriterCommitsSamples) {
  constexpr int kCommits = 20000;
  constexpr int kMaxSamples = 20;
  FrameTreeOptions options;
  options.retained_revisions = 16;
  FrameTree tree(options);
  PutFrame mover = Dynamic("mover", "world", {{kMs, Translation(1, 0, 0)}});
  mover.history = HistoryLimits{1000 * kMs, kMaxSamples};
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()), mover));
  std::atomic<bool> done{false};
  std::atomic<int> failures{0};
  std::atomic<int64_t> reads{0}, events_read{0};
  auto reader = [&](int seed) {
    uint64_t x = static_cast<uint64_t>(seed) * 2654435761u + 1;
    while (!done.load(std::memory_order_acquire)) {
      const int64_t newest = tree.revision();
      x = x * 6364136223846793005ull + 1442695040888963407ull;
      const int64_t r = std::max<int64_t>(2, newest - static_cast<int64_t>((x >> 33) % 16));
      auto snap = tree.SnapshotAt(r);
      if (!snap.ok()) continue;  // compacted meanwhile
      auto latest = (*snap)->Lookup("world", "mover");
      auto after = (*snap)->Lookup("world", "mover", LookupTime::At((r + 1) * kMs));
      if (!latest.ok() || std::abs(latest->X_TS.translation().x - static_cast<double>(r)) > 1e-9 ||
          latest->time_ns != r * kMs || after.ok()) {
        failures.fetch_add(1);
      }
      reads.fetch_add(1, std::memory_order_relaxed);
    }
  };
  auto feed_reader = [&] {
    int64_t after = tree.revision();
    while (!done.load(std::memory_order_acquire)) {
      // A reader that fell behind the retained range starts again inside it.
      const int64_t from = std::max(after, tree.oldest_retained_revision() + 8);
      auto events = tree.ChangesSince(from);
      if (!events.ok()) continue;  // compacted meanwhile
      int64_t expect = from + 1;
      for (const auto& e : *events) {
        const PutFrame& put = std::get<PutFrame>(e->batch.ops[0]);
        if (e->revision != expect || put.name != "mover" || e->changes[0].frame != "mover" ||
            put.poses[0].stamp_ns != e->revision * kMs ||
            std::abs(put.poses[0].X_PC.translation().x - static_cast<double>(e->revision)) > 1e-9) {
          failures.fetch_add(1);
        }
        ++expect;
        events_read.fetch_add(1, std::memory_order_relaxed);
      }
      after = expect - 1;
    }
  };
  std::vector<std::thread> readers;
  readers.emplace_back(reader, 1);
  readers.emplace_back(feed_reader);
  PreparedSample p("mover", "world", "test");
  // Revision r carries x = r at stamp r ms (revision 1 was the seed).
  // Then goes on (bounded) until both readers have read something, for a loaded machine.
  for (int r = 2; r <= 10 * kCommits; ++r) {
    if (r > kCommits && reads.load() > 0 && events_read.load() > 0) break;
    if (MustCommitSample(tree, p, PoseInput{r * kMs, Translation(r, 0, 0)}) != r) break;
    if (r > kCommits) std::this_thread::yield();
  }
  done.store(true, std::memory_order_release);
  for (auto& t : readers) t.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_GT(reads.load(), 0);
  EXPECT_GT(events_read.load(), 0);
  EXPECT_GT(tree.fast_path_revisions(), kCommits * 2 / 3);
}

// A parent deleted and its id reused by another frame, which the prepared frame is then
// re-parented under (with room in its buffer): the sample names a parent that no longer
// exists, so it fails as the batch does (NOT_FOUND), and nothing is appended under the new one.
TEST(CommitSample, TheCacheSeesAParentsIdReusedByAnotherFrame) {
  FakeClock clock;
  FrameTreeOptions options;
  options.clock = clock.AsFunction();
  FrameTree tree(options), twin(options);
  for (FrameTree* t : {&tree, &twin}) {
    MustCommit(*t, Batch(Static("world", "", RigidTransform::Identity()),
                         Static("p", "world", Translation(1, 0, 0)),
                         Seeded("f", "p", 40, -39 * kMs, kMs)));  // newest: 1 ms
  }
  PreparedSample on_p("f", "p", "test");
  MustCommitSample(tree, on_p, PoseInput{2 * kMs, Pose(2)});  // fills the cache
  ASSERT_TRUE(twin.Commit(on_p.ToBatch(PoseInput{2 * kMs, Pose(2)})).ok());
  EXPECT_EQ(tree.fast_path_revisions(), 1);
  const FrameId p_id = tree.snapshot()->Find("p");
  for (FrameTree* t : {&tree, &twin}) {
    MustCommit(*t, Batch(Seeded("f", "world", 3, 10 * kMs, kMs)));  // re-parented away
    MustCommit(*t, Batch(DeleteFrame{"p", false}));
    MustCommit(*t, Batch(Static("x", "world", Translation(0, 1, 0))));
    MustCommit(*t, Batch(Seeded("f", "x", 40, 20 * kMs, kMs)));  // under x, room to append
  }
  ASSERT_EQ(tree.snapshot()->Find("x"), p_id);  // x has p's old id
  const absl::StatusOr<int64_t> got = tree.CommitSample(on_p, PoseInput{100 * kMs, Pose(9)});
  const absl::StatusOr<std::shared_ptr<const ChangeEvent>> want =
      twin.Commit(on_p.ToBatch(PoseInput{100 * kMs, Pose(9)}));
  ASSERT_FALSE(want.ok());
  EXPECT_EQ(got.status(), want.status());
  EXPECT_TRUE(HasCode(got.status(), absl::StatusCode::kNotFound, "'p'")) << got.status();
  auto rec = tree.snapshot()->GetFrame("f");
  ASSERT_TRUE(rec.ok());
  EXPECT_EQ(rec->parent, "x");
  EXPECT_EQ(rec->samples.size(), 40u);
  EXPECT_EQ(tree.revision(), twin.revision());
}

// One commit reads the clock once, on either path, as Commit does: with a clock that moves on
// every reading, CommitSample and Commit(ToBatch) give the same commit times, stamps of
// unstamped poses and arrival times, revision by revision (creating the frame, appending in
// place, a buffer rebuild, a re-parent).
TEST(CommitSample, ReadsTheClockOnceACommit) {
  TimeNs now_a = 1'000'000'000, now_b = 1'000'000'000;
  FrameTreeOptions options_a, options_b;
  options_a.clock = [&now_a] { return now_a += 1000; };
  options_b.clock = [&now_b] { return now_b += 1000; };
  FrameTree a(options_a), b(options_b);
  for (FrameTree* t : {&a, &b}) {
    MustCommit(*t, Batch(Static("world", "", RigidTransform::Identity()),
                         Static("table", "world", Translation(1, 0, 0))));
  }
  PreparedSample on_world("cup", "world", "test");
  PreparedSample on_table("cup", "table", "test");
  for (int i = 1; i <= 40; ++i) {
    PreparedSample& p = i == 30 ? on_table : on_world;
    const PoseInput pose{std::nullopt, Pose(i)};  // stamped with the commit time
    const int64_t r = MustCommitSample(a, p, pose);
    ASSERT_TRUE(b.Commit(p.ToBatch(pose)).ok());
    ASSERT_EQ(r, b.revision());
    auto sa = a.snapshot();
    auto sb = b.snapshot();
    ASSERT_EQ(sa->commit_time_ns(), sb->commit_time_ns()) << "revision " << r;
    auto ra = sa->GetFrame("cup");
    auto rb = sb->GetFrame("cup");
    ASSERT_TRUE(ra.ok() && rb.ok());
    ASSERT_TRUE(SameRecord(*ra, *rb)) << "revision " << r;
    ASSERT_EQ(ra->samples.back().stamp_ns, sa->commit_time_ns());
  }
  EXPECT_EQ(now_a, now_b);  // the same number of readings
  EXPECT_GT(a.fast_path_revisions(), 10);
}

// An event a reader holds (without its snapshot) is never reused: it keeps its revision and
// its sample however many commits follow.
TEST(CommitSample, AHeldEventAloneIsNeverReused) {
  FrameTreeOptions options;
  options.retained_revisions = 2;
  FrameTree tree(options);
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Seeded("a", "world", 100, -99 * kMs, kMs)));  // newest: 0 ms
  PreparedSample p("a", "world", "test");
  const int64_t r = MustCommitSample(tree, p, PoseInput{kMs, Pose(1)});
  std::shared_ptr<const ChangeEvent> event = (*tree.ChangesSince(r - 1))[0];
  const ChangeEvent* address = event.get();
  for (int i = 2; i < 50; ++i) MustCommitSample(tree, p, PoseInput{i * kMs, Pose(i)});
  EXPECT_EQ(event->revision, r);
  ASSERT_EQ(event->batch.ops.size(), 1u);
  EXPECT_EQ(std::get<PutFrame>(event->batch.ops[0]).poses[0].stamp_ns, kMs);
  EXPECT_TRUE(Same(std::get<PutFrame>(event->batch.ops[0]).poses[0].X_PC, Pose(1)));
  for (int64_t k = tree.oldest_retained_revision(); k <= tree.revision(); ++k) {
    EXPECT_NE((*tree.SnapshotAt(k))->event().get(), address) << "revision " << k;
  }
  EXPECT_GT(tree.recycled_snapshots(), 40);
}

}  // namespace
}  // namespace frametree
