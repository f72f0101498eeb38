// The fast path of batches that only append samples to existing dynamic frames: such a
// revision shares every node with the one before and tags its new samples with its revision.
// Each test checks that it was taken (FrameTree::fast_path_revisions) and that every retained
// revision reads exactly what it read when it was the newest, and what the general writer
// produces for the same batches.
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <map>
#include <thread>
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
using testing::MustCommit;
using testing::Near;
using testing::Same;
using testing::SameRecord;
using testing::Static;
using testing::Translation;

constexpr TimeNs kMs = 1'000'000;

// Everything a reader can see of one frame at one revision.
struct Reading {
  absl::StatusOr<FrameRecord> record;
  absl::StatusOr<LookupResult> latest;
  absl::StatusOr<LookupResult> at;  // at a stamp between two samples (may be out of range)
  absl::StatusOr<LookupResult> common;
  int64_t modified = 0;
};

Reading Read(const Snapshot& snap, const std::string& frame, TimeNs at) {
  Reading r{snap.GetFrame(frame, true), snap.Lookup("world", frame, LookupTime::Latest()),
            snap.Lookup("world", frame, LookupTime::At(at)),
            snap.Lookup("world", frame, LookupTime::LatestCommon()),
            snap.ModifiedRevision(snap.Find(frame))};
  return r;
}

::testing::AssertionResult SameResult(const absl::StatusOr<LookupResult>& a,
                                      const absl::StatusOr<LookupResult>& b) {
  if (a.ok() != b.ok()) {
    return ::testing::AssertionFailure() << a.status() << " vs " << b.status();
  }
  if (!a.ok()) {
    if (a.status() == b.status()) return ::testing::AssertionSuccess();
    return ::testing::AssertionFailure() << a.status() << " vs " << b.status();
  }
  if (!Same(a->X_TS, b->X_TS) || a->time_ns != b->time_ns) {
    return ::testing::AssertionFailure() << "different answers";
  }
  return ::testing::AssertionSuccess();
}

::testing::AssertionResult SameReading(const Reading& a, const Reading& b) {
  if (a.record.ok() != b.record.ok()) return ::testing::AssertionFailure() << "record status";
  if (a.record.ok()) {
    auto same = SameRecord(*a.record, *b.record);
    if (!same) return same;
  }
  for (auto same :
       {SameResult(a.latest, b.latest), SameResult(a.at, b.at), SameResult(a.common, b.common)}) {
    if (!same) return same;
  }
  if (a.modified != b.modified) {
    return ::testing::AssertionFailure()
           << "modified revision " << a.modified << " vs " << b.modified;
  }
  return ::testing::AssertionSuccess();
}

RigidTransform Pose(int i) {
  return RigidTransform::FromRotationTranslation(
      Quaternion::FromAxisAngle(Vector3(0, 0, 1), 0.01 * i), Vector3(i, 0.5 * i, 0));
}

// A dynamic frame with `n` samples at first, first + step, ...: its buffer then has room for
// about n / 5 more (a buffer grows by a quarter), so the next appends take the fast path.
PutFrame Seeded(std::string name, std::string parent, int n, TimeNs first, TimeNs step) {
  std::vector<std::pair<TimeNs, RigidTransform>> samples;
  for (int i = 0; i < n; ++i) samples.emplace_back(first + i * step, Pose(i));
  return Dynamic(std::move(name), std::move(parent), std::move(samples));
}

// A tree with `world`, a dynamic `arm` under it (small limits, so appends trim), and a static
// `other` that the general-writer twin updates in every batch.
void Seed(FrameTree& tree) {
  PutFrame arm = Dynamic("arm", "world", {{kMs, Pose(1)}});
  arm.history = HistoryLimits{40 * kMs, 16};
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()), arm,
                         Static("other", "world", Translation(0, 0, 1))));
}

// The fast path against the general writer (a twin tree whose every batch also touches a
// static frame, which sends it down the general path), revision by revision, and every
// retained revision against what it read when it was new: many appends, trims by count and
// by window, buffer rebuilds in between.
TEST(FastAppend, MatchesTheGeneralWriterAndOldRevisionsNeverChange) {
  FakeClock clock;
  FrameTreeOptions options;
  options.clock = clock.AsFunction();
  options.retained_revisions = 32;
  FrameTree fast(options), general(options);
  Seed(fast);
  Seed(general);
  std::map<int64_t, Reading> then;  // what each revision read when it was the newest
  TimeNs stamp = kMs;
  for (int i = 2; i <= 400; ++i) {
    clock.now += 1000;
    // Mostly one sample 1 ms later; sometimes three; sometimes a jump past the window; some
    // unstamped (the commit time).
    std::vector<std::pair<TimeNs, RigidTransform>> samples;
    const int n = i % 7 == 0 ? 3 : 1;
    for (int k = 0; k < n; ++k) {
      stamp += i % 50 == 0 ? 45 * kMs : kMs;
      samples.emplace_back(stamp, Pose(i * 10 + k));
    }
    PutFrame put = Dynamic("arm", "world", samples);
    if (i % 11 == 0) {
      put.poses.back().stamp_ns.reset();
      stamp = std::max(stamp, clock.now);
      clock.now = stamp;  // the commit time is the newest stamp
    }
    MustCommit(fast, Batch(put));
    MustCommit(general, Batch(put, Static("other", "world", Translation(0, 0, 1))));
    const TimeNs probe = stamp - 2 * kMs - kMs / 2;
    Reading a = Read(*fast.snapshot(), "arm", probe);
    Reading b = Read(*general.snapshot(), "arm", probe);
    ASSERT_TRUE(a.record.ok());
    EXPECT_EQ(a.record->modified_revision, i);
    EXPECT_TRUE(SameReading(a, b)) << "revision " << i;
    then.emplace(i, std::move(a));
    // Every retained revision still reads what it read then.
    if (i % 10 == 0) {
      for (int64_t r = fast.oldest_retained_revision(); r <= i; ++r) {
        if (r < 2) continue;
        auto snap = fast.SnapshotAt(r);
        ASSERT_TRUE(snap.ok()) << snap.status();
        const Reading& old = then.at(r);
        const TimeNs old_probe = old.record->samples.back().stamp_ns - 2 * kMs - kMs / 2;
        EXPECT_TRUE(SameReading(Read(**snap, "arm", old_probe), old)) << "revision " << r;
      }
    }
  }
  // Almost every batch took the fast path (the exceptions: a full buffer is rebuilt by the
  // general writer); the twin never did.
  EXPECT_GT(fast.fast_path_revisions(), 250);
  EXPECT_EQ(general.fast_path_revisions(), 0);
  // The records of the whole tree agree too.
  auto fast_list = fast.snapshot()->ListFrames("", true);
  auto general_list = general.snapshot()->ListFrames("", true);
  ASSERT_TRUE(fast_list.ok() && general_list.ok());
  ASSERT_EQ(fast_list->size(), general_list->size());
  EXPECT_TRUE(SameRecord((*fast_list)[0], (*general_list)[0]));  // "arm"
}

TEST(FastAppend, AnOldRevisionKeepsSamplesANewerOneTrimmed) {
  // A restored edge's buffer has a quarter of room: 100 samples, -90 .. 9 ms.
  FrameRecord world;
  world.name = "world";
  world.samples.push_back(Sample{0, RigidTransform::Identity()});
  FrameRecord arm;
  arm.name = "arm";
  arm.parent = "world";
  arm.kind = FrameKind::kDynamic;
  for (int i = 0; i < 100; ++i) arm.samples.push_back(Sample{(i - 90) * kMs, Pose(i)});
  arm.history = HistoryLimits{15 * kMs, 1000};
  arm.authority = "test";
  auto restored = FrameTree::Restore({}, 1, 0, {world, arm});
  ASSERT_TRUE(restored.ok()) << restored.status();
  FrameTree& tree = **restored;
  // Keeps 5 .. 10 and 20 ms (7 samples).
  MustCommit(tree, Batch(Dynamic("arm", "world", {{10 * kMs, Pose(1)}, {20 * kMs, Pose(2)}})));
  const int64_t before = tree.revision();
  // 30 ms: every sample before 15 ms leaves the window, 20 and 30 stay.
  MustCommit(tree, Batch(Dynamic("arm", "world", {{30 * kMs, Pose(3)}})));
  EXPECT_EQ(tree.fast_path_revisions(), 2);
  auto old = tree.SnapshotAt(before);
  ASSERT_TRUE(old.ok());
  auto at_old = (*old)->Lookup("world", "arm", LookupTime::At(12 * kMs));
  ASSERT_TRUE(at_old.ok()) << at_old.status();
  EXPECT_TRUE(HasCode(tree.snapshot()->Lookup("world", "arm", LookupTime::At(12 * kMs)).status(),
                      absl::StatusCode::kOutOfRange, "[20000000, 30000000]"));
  EXPECT_TRUE(HasCode((*old)->Lookup("world", "arm", LookupTime::At(25 * kMs)).status(),
                      absl::StatusCode::kOutOfRange, "after its last"));
  EXPECT_EQ((*old)->GetFrame("arm")->samples.size(), 7u);
  EXPECT_EQ((*old)->GetFrame("arm")->samples.front().stamp_ns, 5 * kMs);
  EXPECT_EQ(tree.snapshot()->GetFrame("arm")->samples.size(), 2u);
  EXPECT_EQ((*old)->ModifiedRevision((*old)->Find("arm")), before);
  EXPECT_EQ(tree.snapshot()->ModifiedRevision(tree.snapshot()->Find("arm")), before + 1);
  EXPECT_TRUE(Near((*old)->Lookup("world", "arm")->X_TS, Pose(2)));
  EXPECT_TRUE(Near(tree.snapshot()->Lookup("world", "arm")->X_TS, Pose(3)));
}

TEST(FastAppend, TheChangeFeedHasEveryFastRevision) {
  FakeClock clock;
  FrameTreeOptions options;
  options.clock = clock.AsFunction();
  FrameTree tree(options);
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Seeded("a", "world", 100, -99 * kMs, kMs),
                         Seeded("b", "a", 100, -98 * kMs, kMs)));
  const int64_t start = tree.revision();
  for (int i = 0; i < 10; ++i) {
    clock.now += kMs;
    PutFrame a = Dynamic("a", "world", {});
    a.poses.push_back(PoseInput{std::nullopt, Pose(10 + i)});  // takes the commit time
    MustCommit(tree, Batch(a, Dynamic("b", "a", {{(2 + i) * kMs, Pose(20 + i)}})));
  }
  EXPECT_EQ(tree.fast_path_revisions(), 10);
  auto events = tree.ChangesSince(start);
  ASSERT_TRUE(events.ok());
  ASSERT_EQ(events->size(), 10u);
  for (int i = 0; i < 10; ++i) {
    const ChangeEvent& e = *(*events)[i];
    EXPECT_EQ(e.revision, start + 1 + i);
    EXPECT_EQ(e.authority, "test");
    EXPECT_EQ(e.commit_time_ns, 1'000'000'000 + (i + 1) * kMs);
    ASSERT_EQ(e.changes.size(), 2u);
    EXPECT_EQ(e.changes[0].frame, "a");
    EXPECT_EQ(e.changes[0].kind, ChangeKind::kUpdated);
    EXPECT_EQ(e.changes[0].parent, "world");
    EXPECT_EQ(e.changes[1].frame, "b");
    EXPECT_EQ(e.changes[1].parent, "a");
    const auto& put = std::get<PutFrame>(e.batch.ops[0]);
    ASSERT_EQ(put.poses.size(), 1u);
    EXPECT_EQ(put.poses[0].stamp_ns, e.commit_time_ns);  // the stamp used is recorded
  }
  // Replaying the feed onto a copy of the first revision rebuilds the same tree.
  auto first = tree.SnapshotAt(start);
  ASSERT_TRUE(first.ok());
  auto copy = FrameTree::Restore(options, start, (*first)->commit_time_ns(),
                                 *(*first)->ListFrames("", true));
  ASSERT_TRUE(copy.ok()) << copy.status();
  for (const auto& e : *events) ASSERT_TRUE((*copy)->Replay(*e).ok());
  for (const char* f : {"a", "b"}) {
    EXPECT_TRUE(SameRecord(*(*copy)->snapshot()->GetFrame(f), *tree.snapshot()->GetFrame(f)));
  }
}

TEST(FastAppend, PairWatchSeesAppends) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Seeded("a", "world", 100, -98 * kMs, kMs),
                         Seeded("c", "world", 100, -98 * kMs, kMs)));
  PairWatch watch("world", "a");
  EXPECT_TRUE(watch.Changed(*tree.snapshot()));
  EXPECT_FALSE(watch.Changed(*tree.snapshot()));
  MustCommit(tree, Batch(Dynamic("c", "world", {{2 * kMs, Pose(2)}})));  // off the path
  EXPECT_FALSE(watch.Changed(*tree.snapshot()));
  MustCommit(tree, Batch(Dynamic("a", "world", {{2 * kMs, Pose(2)}})));
  EXPECT_TRUE(watch.Changed(*tree.snapshot()));
  EXPECT_EQ(tree.fast_path_revisions(), 2);
}

// Discarded staged revisions leave nothing behind, although their samples went into buffers
// the published revisions share; the revision numbers are used again.
TEST(FastAppend, DiscardedStagedAppendsAreForgotten) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Seeded("a", "world", 100, -98 * kMs, kMs),
                         Seeded("b", "world", 100, -98 * kMs, kMs)));
  const int64_t base = tree.revision();
  ASSERT_TRUE(tree.Stage(Batch(Dynamic("a", "world", {{2 * kMs, Pose(2)}}))).ok());
  ASSERT_TRUE(tree.Stage(Batch(Dynamic("a", "world", {{3 * kMs, Pose(3)}}))).ok());
  EXPECT_EQ(tree.staged_snapshot()->GetFrame("a")->samples.size(), 102u);
  EXPECT_EQ(tree.snapshot()->GetFrame("a")->samples.size(), 100u);  // not published
  tree.DiscardStaged();
  EXPECT_EQ(tree.snapshot()->GetFrame("a")->samples.size(), 100u);
  // The next revisions (same numbers as the discarded ones) do not see the discarded samples,
  // whether they take the fast path (a) or touch another frame only (b).
  MustCommit(tree, Batch(Dynamic("b", "world", {{2 * kMs, Pose(5)}})));
  EXPECT_EQ(tree.revision(), base + 1);
  EXPECT_EQ(tree.snapshot()->GetFrame("a")->samples.size(), 100u);
  EXPECT_EQ(tree.snapshot()->GetFrame("a")->modified_revision, base);
  MustCommit(tree, Batch(Dynamic("a", "world", {{5 * kMs, Pose(7)}})));
  auto a = tree.snapshot()->GetFrame("a");
  ASSERT_EQ(a->samples.size(), 101u);
  EXPECT_EQ(a->samples[100].stamp_ns, 5 * kMs);
  EXPECT_TRUE(Near(a->samples[100].X_PC, Pose(7)));
  EXPECT_EQ(a->modified_revision, base + 2);
  // A staged revision that is published is kept.
  ASSERT_TRUE(tree.Stage(Batch(Dynamic("a", "world", {{6 * kMs, Pose(8)}}))).ok());
  tree.PublishStaged();
  EXPECT_EQ(tree.snapshot()->GetFrame("a")->samples.size(), 102u);
  EXPECT_EQ(tree.fast_path_revisions(), 5);
}

// What does not qualify goes down the general path, with its usual answers.
TEST(FastAppend, OtherBatchesTakeTheGeneralPath) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Static("x", "world", RigidTransform::Identity()),
                         Dynamic("a", "world", {{10 * kMs, Pose(1)}})));
  // Same stamp: a replacement. Older stamp: a late insert. A new parent. Another authority.
  MustCommit(tree, Batch(Dynamic("a", "world", {{10 * kMs, Pose(2)}})));
  EXPECT_TRUE(Near(tree.snapshot()->Lookup("world", "a")->X_TS, Pose(2)));
  MustCommit(tree, Batch(Dynamic("a", "world", {{20 * kMs, Pose(3)}, {15 * kMs, Pose(4)}})));
  EXPECT_EQ(tree.snapshot()->GetFrame("a")->samples.size(), 3u);
  WriteBatch other = Batch(Dynamic("a", "world", {{30 * kMs, Pose(5)}}));
  other.authority = "someone else";
  MustCommit(tree, std::move(other));
  EXPECT_EQ(tree.snapshot()->GetFrame("a")->authority, "someone else");
  // The same frame twice in one batch.
  MustCommit(tree, Batch(Dynamic("a", "world", {{40 * kMs, Pose(6)}}),
                         Dynamic("a", "world", {{50 * kMs, Pose(7)}})));
  EXPECT_EQ(tree.snapshot()->GetFrame("a")->samples.size(), 6u);
  MustCommit(tree, Batch(Dynamic("a", "x", {{60 * kMs, Pose(8)}})));
  EXPECT_EQ(tree.snapshot()->GetFrame("a")->samples.size(), 1u);  // re-parenting clears
  EXPECT_EQ(tree.fast_path_revisions(), 0);
  // A rejected batch changes nothing, on either path.
  EXPECT_FALSE(tree.Commit(Batch(Dynamic("a", "x", {{70 * kMs, Pose(9)}}),
                                 Dynamic("nope", "missing", {{70 * kMs, Pose(9)}})))
                   .ok());
  EXPECT_FALSE(tree.Commit(Batch(Dynamic("a", "x", {{70 * kMs, Pose(9)}}),
                                 Dynamic("a", "x", {{65 * kMs - 20'000 * kMs, Pose(9)}})))
                   .ok());
  EXPECT_EQ(tree.snapshot()->GetFrame("a")->samples.size(), 1u);
  // With room in its buffer, the next append takes the fast path.
  MustCommit(tree, Batch(Seeded("a", "x", 40, 70 * kMs, kMs)));
  EXPECT_EQ(tree.fast_path_revisions(), 0);  // (the buffer grew)
  MustCommit(tree, Batch(Dynamic("a", "x", {{200 * kMs, Pose(9)}})));
  EXPECT_EQ(tree.snapshot()->GetFrame("a")->samples.size(), 42u);
  EXPECT_EQ(tree.fast_path_revisions(), 1);
}

// A rejected batch leaves nothing in the buffers either: the general writer appends in place
// (past every published view) before a later operation fails, and the next revision, with
// the same number, must not see that sample.
TEST(FastAppend, ARejectedBatchLeavesNoSampleBehind) {
  for (bool staged : {false, true}) {
    SCOPED_TRACE(staged ? "staged" : "committed");
    FrameTree tree;
    MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                           Static("x", "world", RigidTransform::Identity()),
                           Seeded("a", "world", 100, -98 * kMs, kMs)));
    WriteBatch bad = Batch(Static("x", "world", Translation(1, 0, 0)),  // the general path
                           Dynamic("a", "world", {{5 * kMs, Pose(5)}}),
                           Dynamic("nope", "missing", {{5 * kMs, Pose(5)}}));
    EXPECT_TRUE(
        HasCode(staged ? tree.Stage(std::move(bad)).status() : tree.Commit(std::move(bad)).status(),
                absl::StatusCode::kNotFound, "missing"));
    // The next revision touches only x (general path) and then a (fast path).
    MustCommit(tree, Batch(Static("x", "world", Translation(2, 0, 0))));
    auto a = tree.snapshot()->GetFrame("a");
    ASSERT_EQ(a->samples.size(), 100u);
    EXPECT_EQ(a->samples.back().stamp_ns, kMs);
    EXPECT_EQ(a->modified_revision, 1);
    MustCommit(tree, Batch(Dynamic("a", "world", {{6 * kMs, Pose(6)}})));
    a = tree.snapshot()->GetFrame("a");
    ASSERT_EQ(a->samples.size(), 101u);
    EXPECT_EQ(a->samples[99].stamp_ns, kMs);
    EXPECT_EQ(a->samples[100].stamp_ns, 6 * kMs);
    EXPECT_EQ(tree.fast_path_revisions(), 1);
  }
}

TEST(FastAppend, AppendsKeepATtlFrameAlive) {
  FakeClock clock;
  FrameTreeOptions options;
  options.clock = clock.AsFunction();
  FrameTree tree(options);
  PutFrame robot = Seeded("robot", "world", 100, clock.now - 99 * kMs, kMs);
  robot.ttl_ns = 5 * kMs;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()), robot));
  for (int i = 1; i <= 5; ++i) {
    clock.now += 4 * kMs;
    MustCommit(tree, Batch(Dynamic("robot", "world", {{clock.now, Pose(1 + i)}})));
    auto expired = tree.ExpireStale(clock.now + kMs);  // 1 ms after the last pose: alive
    ASSERT_TRUE(expired.ok());
    EXPECT_EQ(*expired, nullptr);
  }
  EXPECT_EQ(tree.fast_path_revisions(), 5);
  EXPECT_EQ(tree.snapshot()->GetFrame("robot")->last_arrival_ns, clock.now);
  auto expired = tree.ExpireStale(clock.now + 5 * kMs);
  ASSERT_TRUE(expired.ok());
  ASSERT_NE(*expired, nullptr);
  EXPECT_FALSE(tree.snapshot()->Contains("robot"));
}

// Readers at every retained revision while the writer appends (fast path only): each
// revision r reads x = r at its newest sample, its own trimmed range, and never anything
// appended after it. Run under FRAMETREE_TSAN too.
TEST(FastAppend, ReadersAtRetainedRevisionsWhileTheWriterAppends) {
  constexpr int kBatches = 20000;
  constexpr int kMaxSamples = 20;
  FrameTreeOptions options;
  options.retained_revisions = 16;
  FrameTree tree(options);
  PutFrame mover = Dynamic("mover", "world", {{kMs, Translation(1, 0, 0)}});
  mover.history = HistoryLimits{1000 * kMs, kMaxSamples};
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()), mover));
  std::atomic<bool> done{false};
  std::atomic<int> failures{0};
  std::atomic<int64_t> reads{0};
  std::atomic<int> readers_reading{0};  // readers that have done their first read
  auto reader = [&](int seed) {
    int64_t n = 0;
    uint64_t x = static_cast<uint64_t>(seed) * 2654435761u + 1;
    while (!done.load(std::memory_order_acquire)) {
      const int64_t newest = tree.revision();
      x = x * 6364136223846793005ull + 1442695040888963407ull;
      const int64_t r = std::max<int64_t>(1, newest - static_cast<int64_t>((x >> 33) % 16));
      auto snap = tree.SnapshotAt(r);
      if (!snap.ok()) continue;  // compacted meanwhile
      // Revision r's newest sample is x = r at stamp r ms, its oldest x = r - 19 (or 1).
      auto latest = (*snap)->Lookup("world", "mover");
      auto oldest = (*snap)->Lookup(
          "world", "mover", LookupTime::At(std::max<int64_t>(1, r - kMaxSamples + 1) * kMs));
      auto before = (*snap)->Lookup("world", "mover", LookupTime::At((r - kMaxSamples) * kMs));
      auto after = (*snap)->Lookup("world", "mover", LookupTime::At((r + 1) * kMs));
      if (!latest.ok() || !oldest.ok() ||
          std::abs(latest->X_TS.translation().x - static_cast<double>(r)) > 1e-9 ||
          latest->time_ns != r * kMs || after.ok() || (r > kMaxSamples && before.ok())) {
        failures.fetch_add(1);
      }
      if (++n == 1) readers_reading.fetch_add(1);
    }
    reads.fetch_add(n);
  };
  std::vector<std::thread> readers;
  for (int i = 0; i < 2; ++i) readers.emplace_back(reader, i);
  // The writer starts once both readers read, so that they overlap it however threads are
  // scheduled (a generous deadline turns a stuck reader into a failure, not a hang).
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (readers_reading.load() < 2 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::yield();
  }
  EXPECT_EQ(readers_reading.load(), 2) << "the readers did not start within 60 s";
  for (int i = 2; i <= kBatches; ++i) {
    MustCommit(tree, Batch(Dynamic("mover", "world", {{i * kMs, Translation(i, 0, 0)}})));
  }
  done.store(true, std::memory_order_release);
  for (auto& t : readers) t.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_GT(reads.load(), 0);
  EXPECT_GT(tree.fast_path_revisions(), kBatches * 2 / 3);
}

}  // namespace
}  // namespace frametree
