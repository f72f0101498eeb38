// CommitSample against the batch it stands for: results, errors, history rules (commit_sample.cc).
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

::testing::AssertionResult SameResult(const absl::StatusOr<LookupResult>& a,
                                      const absl::StatusOr<LookupResult>& b) {
  if (a.ok() != b.ok() || (!a.ok() && a.status() != b.status())) {
    return ::testing::AssertionFailure() << a.status() << " vs " << b.status();
  }
  if (a.ok() && (!Same(a->X_TS, b->X_TS) || a->time_ns != b->time_ns)) {
    return ::testing::AssertionFailure() << "different answers";
  }
  return ::testing::AssertionSuccess();
}

// Everything a reader sees of the whole tree at one snapshot: every frame's record with its
// samples, and lookups of each frame against world (latest, interpolated at `at`, common).
::testing::AssertionResult SameSnapshot(const Snapshot& a, const Snapshot& b, TimeNs at) {
  if (a.revision() != b.revision() || a.commit_time_ns() != b.commit_time_ns() ||
      a.frame_count() != b.frame_count()) {
    return ::testing::AssertionFailure()
           << "revision " << a.revision() << " vs " << b.revision() << ", frames "
           << a.frame_count() << " vs " << b.frame_count();
  }
  auto la = a.ListFrames("", true);
  auto lb = b.ListFrames("", true);
  if (!la.ok() || !lb.ok() || la->size() != lb->size()) {
    return ::testing::AssertionFailure() << "frame lists differ";
  }
  for (std::size_t i = 0; i < la->size(); ++i) {
    auto same = SameRecord((*la)[i], (*lb)[i]);
    if (!same) return same << " at revision " << a.revision();
    const std::string& f = (*la)[i].name;
    if (a.ModifiedRevision(a.Find(f)) != b.ModifiedRevision(b.Find(f))) {
      return ::testing::AssertionFailure() << "modified revision of " << f;
    }
    if (!a.Contains("world") || f == "world") continue;
    for (LookupTime t : {LookupTime::Latest(), LookupTime::At(at), LookupTime::LatestCommon()}) {
      auto same_lookup = SameResult(a.Lookup("world", f, t), b.Lookup("world", f, t));
      if (!same_lookup) return same_lookup << " (" << f << " at revision " << a.revision() << ")";
    }
  }
  return ::testing::AssertionSuccess();
}

::testing::AssertionResult SameEvent(const ChangeEvent& a, const ChangeEvent& b) {
  auto fail = [&](const char* what) {
    return ::testing::AssertionFailure() << what << " differs in revision " << a.revision;
  };
  if (a.revision != b.revision || a.commit_time_ns != b.commit_time_ns || a.source != b.source) {
    return fail("header");
  }
  if (a.authority != b.authority || a.batch.authority != b.batch.authority) {
    return fail("authority");
  }
  if (a.batch.expected_revision != b.batch.expected_revision) return fail("expected_revision");
  if (a.changes.size() != b.changes.size()) return fail("change count");
  for (std::size_t i = 0; i < a.changes.size(); ++i) {
    if (a.changes[i].frame != b.changes[i].frame || a.changes[i].kind != b.changes[i].kind ||
        a.changes[i].parent != b.changes[i].parent) {
      return fail("change");
    }
  }
  if (a.batch.ops.size() != b.batch.ops.size()) return fail("op count");
  for (std::size_t i = 0; i < a.batch.ops.size(); ++i) {
    const PutFrame* pa = std::get_if<PutFrame>(&a.batch.ops[i]);
    const PutFrame* pb = std::get_if<PutFrame>(&b.batch.ops[i]);
    if (pa == nullptr || pb == nullptr) return fail("op type");
    if (pa->name != pb->name || pa->parent != pb->parent || pa->kind != pb->kind ||
        pa->ttl_ns != pb->ttl_ns || pa->history.has_value() != pb->history.has_value() ||
        pa->poses.size() != pb->poses.size()) {
      return fail("op");
    }
    for (std::size_t k = 0; k < pa->poses.size(); ++k) {
      if (pa->poses[k].stamp_ns != pb->poses[k].stamp_ns ||
          !Same(pa->poses[k].X_PC, pb->poses[k].X_PC)) {
        return fail("pose");
      }
    }
  }
  return ::testing::AssertionSuccess();
}

// The equivalence, on a long run over two frames: `sample` commits with CommitSample, `batch`
// commits prepared.ToBatch(pose) with Commit (the same events expected, field by field), and
// `general` commits the same batch plus an update of a static frame, which sends every one of
// its commits down the general writer (the same readings expected). Stamps mostly 1 ms apart,
// with late samples inside the window, corrections at an existing stamp, jumps past the
// window, unstamped poses (the commit time), count trims and buffer rebuilds; both frames'
// PreparedSamples take turns, so reused events are filled by the other one too. After every
// commit the newest snapshots agree; every 25 commits every retained revision still reads what
// it read when it was the newest, and ChangesSince from the oldest retained revision agrees.
TEST(CommitSample, EqualsTheGeneralWriterRevisionByRevision) {
  FakeClock clock;
  FrameTreeOptions options;
  options.clock = clock.AsFunction();
  options.retained_revisions = 16;
  FrameTree sample(options), batch(options), general(options);
  PutFrame arm = Dynamic("arm", "world", {{kMs, Pose(1)}});
  arm.history = HistoryLimits{60 * kMs, 24};
  PutFrame hand = Dynamic("hand", "arm", {{kMs, Pose(2)}});
  for (FrameTree* t : {&sample, &batch, &general}) {
    MustCommit(*t, Batch(Static("world", "", RigidTransform::Identity()), arm, hand,
                         Static("other", "world", Translation(0, 0, 1))));
  }
  PreparedSample arm_writer("arm", "world", "test");
  PreparedSample hand_writer("hand", "arm", "test");
  std::map<int64_t, std::shared_ptr<const Snapshot>> then;  // `batch`'s snapshot of each revision
  TimeNs stamp[2] = {kMs, kMs};
  for (int i = 0; i < 600; ++i) {
    clock.now += 700'000;
    const int which = (i / 3) % 2;  // three commits to one frame, then three to the other
    PreparedSample& prepared = which == 0 ? arm_writer : hand_writer;
    TimeNs& s = stamp[which];
    PoseInput pose{std::nullopt, Pose(i)};
    if (i % 97 == 13) {
      pose.stamp_ns = s - 5 * kMs;  // late, inside the window: inserted in order
    } else if (i % 89 == 7) {
      pose.stamp_ns = s;  // a correction of the newest sample
    } else if (i % 61 == 5) {
      s += 80 * kMs;  // past the whole window: every older sample is trimmed
      pose.stamp_ns = s;
    } else if (i % 17 == 3) {
      s = std::max(s + 1, clock.now);  // unstamped: the commit time, newer than the newest
      clock.now = s;
    } else {
      s += kMs;
      pose.stamp_ns = s;
    }
    const int64_t r = MustCommitSample(sample, prepared, pose);
    ASSERT_EQ(MustCommit(batch, prepared.ToBatch(pose)), r);
    WriteBatch twin = prepared.ToBatch(pose);
    twin.ops.push_back(Static("other", "world", Translation(0, 0, 1 + i)));
    ASSERT_EQ(MustCommit(general, std::move(twin)), r);
    const TimeNs probe = s - 2 * kMs - kMs / 2;
    ASSERT_TRUE(SameSnapshot(*sample.snapshot(), *batch.snapshot(), probe)) << "commit " << i;
    // `general` has "other" changed every revision: compare the two dynamic frames only.
    for (const char* f : {"arm", "hand"}) {
      ASSERT_TRUE(SameRecord(*sample.snapshot()->GetFrame(f), *general.snapshot()->GetFrame(f)))
          << "commit " << i;
      ASSERT_TRUE(SameResult(sample.snapshot()->Lookup("world", f, LookupTime::At(probe)),
                             general.snapshot()->Lookup("world", f, LookupTime::At(probe))));
    }
    then[r] = batch.snapshot();
    if (i % 25 == 24) {
      for (int64_t old = sample.oldest_retained_revision(); old <= r; ++old) {
        auto a = sample.SnapshotAt(old);
        ASSERT_TRUE(a.ok()) << a.status();
        ASSERT_TRUE(SameSnapshot(**a, *then.at(old), probe)) << "retained revision " << old;
      }
      const int64_t from = sample.oldest_retained_revision();
      auto ea = sample.ChangesSince(from);
      auto eb = batch.ChangesSince(from);
      ASSERT_TRUE(ea.ok() && eb.ok());
      ASSERT_EQ(ea->size(), eb->size());
      ASSERT_EQ(static_cast<int64_t>(ea->size()), r - from);
      for (std::size_t k = 0; k < ea->size(); ++k) {
        ASSERT_TRUE(SameEvent(*(*ea)[k], *(*eb)[k]));
      }
    }
  }
  // Most commits took the in-place path (the rest: late samples, corrections, full buffers).
  EXPECT_GT(sample.fast_path_revisions(), 400);
  EXPECT_GT(sample.recycled_events(), 400);  // events were reused, by both PreparedSamples
  EXPECT_EQ(general.fast_path_revisions(), 0);
}

TEST(CommitSample, ToBatchIsOnePutFrameOfADynamicFrame) {
  PreparedSample p("arm", "world", "me");
  WriteBatch b = p.ToBatch(PoseInput{5 * kMs, Pose(3)});
  EXPECT_EQ(b.authority, "me");
  EXPECT_FALSE(b.expected_revision.has_value());
  ASSERT_EQ(b.ops.size(), 1u);
  const PutFrame& put = std::get<PutFrame>(b.ops[0]);
  EXPECT_EQ(put.name, "arm");
  EXPECT_EQ(put.parent, "world");
  EXPECT_EQ(put.kind, FrameKind::kDynamic);
  EXPECT_FALSE(put.ttl_ns.has_value());
  EXPECT_FALSE(put.history.has_value());
  ASSERT_EQ(put.poses.size(), 1u);
  EXPECT_EQ(put.poses[0].stamp_ns, 5 * kMs);
  EXPECT_TRUE(Same(put.poses[0].X_PC, Pose(3)));
}

// The errors are those of the batch, and a rejected sample changes nothing.
TEST(CommitSample, ErrorsAreTheBatchsAndChangeNothing) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Seeded("arm", "world", 100, kMs, kMs)));  // newest: 100 ms
  const int64_t before = tree.revision();
  PreparedSample orphan("new", "missing", "test");
  EXPECT_TRUE(HasCode(tree.CommitSample(orphan, PoseInput{kMs, Pose(1)}).status(),
                      absl::StatusCode::kNotFound, "parent frame 'missing' of frame 'new'"));
  PreparedSample bad_name("bad//name", "world", "test");
  EXPECT_TRUE(HasCode(tree.CommitSample(bad_name, PoseInput{kMs, Pose(1)}).status(),
                      absl::StatusCode::kInvalidArgument, "ops[0].name"));
  PreparedSample bad_parent("ok", "/rooted", "test");
  EXPECT_TRUE(HasCode(tree.CommitSample(bad_parent, PoseInput{kMs, Pose(1)}).status(),
                      absl::StatusCode::kInvalidArgument, "ops[0].parent"));
  PreparedSample self("arm", "arm", "test");
  EXPECT_TRUE(HasCode(tree.CommitSample(self, PoseInput{200 * kMs, Pose(1)}).status(),
                      absl::StatusCode::kFailedPrecondition, "its own parent"));
  // Older than the 10 s window behind the newest stamp (100 ms).
  PreparedSample arm("arm", "world", "test");
  EXPECT_TRUE(HasCode(tree.CommitSample(arm, PoseInput{100 * kMs - 10'001 * kMs, Pose(1)}).status(),
                      absl::StatusCode::kOutOfRange, "older than its history window"));
  EXPECT_EQ(tree.revision(), before);
  EXPECT_EQ(tree.snapshot()->GetFrame("arm")->samples.size(), 100u);
  EXPECT_FALSE(tree.snapshot()->Contains("new"));
  // While revisions are staged, as Commit.
  ASSERT_TRUE(tree.Stage(Batch(Dynamic("arm", "world", {{101 * kMs, Pose(2)}}))).ok());
  EXPECT_TRUE(HasCode(tree.CommitSample(arm, PoseInput{102 * kMs, Pose(3)}).status(),
                      absl::StatusCode::kFailedPrecondition, "staged"));
  tree.DiscardStaged();
  // After the discard, the revision number is used again and the discarded sample is gone.
  EXPECT_EQ(MustCommitSample(tree, arm, PoseInput{102 * kMs, Pose(3)}), before + 1);
  auto rec = tree.snapshot()->GetFrame("arm");
  ASSERT_EQ(rec->samples.size(), 101u);
  EXPECT_EQ(rec->samples[99].stamp_ns, 100 * kMs);
  EXPECT_EQ(rec->samples[100].stamp_ns, 102 * kMs);
  EXPECT_EQ(tree.fast_path_revisions(), 2);  // the staged one, then this one
}

// A frame that does not exist is created (as the PutFrame would), and then extended in place.
TEST(CommitSample, CreatesAMissingFrameThenAppendsInPlace) {
  FakeClock clock;
  FrameTreeOptions options;
  options.clock = clock.AsFunction();
  FrameTree tree(options);
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity())));
  PreparedSample p("robot", "world", "driver");
  const int64_t created = MustCommitSample(tree, p, PoseInput{kMs, Pose(1)});
  auto events = tree.ChangesSince(created - 1);
  ASSERT_TRUE(events.ok());
  ASSERT_EQ(events->size(), 1u);
  ASSERT_EQ((*events)[0]->changes.size(), 1u);
  EXPECT_EQ((*events)[0]->changes[0].kind, ChangeKind::kCreated);
  EXPECT_EQ(tree.fast_path_revisions(), 0);
  // The new edge's buffer grows by a quarter when full (by the general writer); in between,
  // samples go in place.
  for (int i = 2; i <= 30; ++i) {
    clock.now += kMs;
    MustCommitSample(tree, p, PoseInput{i * kMs, Pose(i)});
  }
  EXPECT_GE(tree.fast_path_revisions(), 15);
  auto rec = tree.snapshot()->GetFrame("robot");
  ASSERT_TRUE(rec.ok());
  EXPECT_EQ(rec->kind, FrameKind::kDynamic);
  EXPECT_EQ(rec->authority, "driver");
  EXPECT_EQ(rec->samples.size(), 30u);
  EXPECT_EQ(rec->modified_revision, tree.revision());
  EXPECT_EQ(rec->last_arrival_ns, clock.now);
  EXPECT_TRUE(Near(tree.snapshot()->Lookup("world", "robot")->X_TS, Pose(30)));
}

// History rules: a correction at an existing stamp replaces the sample (a change), a late
// sample inside the window is inserted in order, the count limit trims the oldest, an
// unstamped pose takes the commit time (and the event records it).
TEST(CommitSample, HistoryRulesAreThoseOfPutFrame) {
  FakeClock clock;
  FrameTreeOptions options;
  options.clock = clock.AsFunction();
  FrameTree tree(options);
  PutFrame arm = Dynamic("arm", "world", {{10 * kMs, Pose(1)}, {20 * kMs, Pose(2)}});
  arm.history = HistoryLimits{1000 * kMs, 4};
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()), arm));
  PreparedSample p("arm", "world", "test");
  // Correction of the newest.
  const int64_t corrected = MustCommitSample(tree, p, PoseInput{20 * kMs, Pose(7)});
  auto rec = tree.snapshot()->GetFrame("arm");
  ASSERT_EQ(rec->samples.size(), 2u);
  EXPECT_TRUE(Near(rec->samples[1].X_PC, Pose(7)));
  EXPECT_EQ(rec->modified_revision, corrected);
  // A late sample between the two.
  MustCommitSample(tree, p, PoseInput{15 * kMs, Pose(5)});
  rec = tree.snapshot()->GetFrame("arm");
  ASSERT_EQ(rec->samples.size(), 3u);
  EXPECT_EQ(rec->samples[1].stamp_ns, 15 * kMs);
  EXPECT_EQ(tree.fast_path_revisions(), 0);
  // Newer samples, in place; the count limit (4) drops the oldest.
  MustCommitSample(tree, p, PoseInput{30 * kMs, Pose(3)});
  MustCommitSample(tree, p, PoseInput{40 * kMs, Pose(4)});
  rec = tree.snapshot()->GetFrame("arm");
  ASSERT_EQ(rec->samples.size(), 4u);
  EXPECT_EQ(rec->samples.front().stamp_ns, 15 * kMs);
  // Unstamped: the commit time, recorded in the event.
  clock.now = 50 * kMs;
  const int64_t r = MustCommitSample(tree, p, PoseInput{std::nullopt, Pose(9)});
  rec = tree.snapshot()->GetFrame("arm");
  EXPECT_EQ(rec->samples.back().stamp_ns, 50 * kMs);
  auto snap = tree.SnapshotAt(r);
  ASSERT_TRUE(snap.ok());
  const PutFrame& recorded = std::get<PutFrame>((*snap)->event()->batch.ops[0]);
  EXPECT_EQ(recorded.poses[0].stamp_ns, 50 * kMs);
  EXPECT_EQ((*snap)->event()->commit_time_ns, 50 * kMs);
  EXPECT_EQ((*snap)->event()->changes[0].kind, ChangeKind::kUpdated);
  EXPECT_GE(tree.fast_path_revisions(), 2);
}

// Authority: a sample from another authority is the frame's new authority (the general
// path), after which that authority's samples go in place; the event names it.
TEST(CommitSample, AuthorityIsRecordedAndChecked) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Seeded("arm", "world", 100, -98 * kMs, kMs)));  // newest: 1 ms
  PreparedSample mine("arm", "world", "test");
  PreparedSample theirs("arm", "world", "other");
  MustCommitSample(tree, mine, PoseInput{2 * kMs, Pose(2)});
  EXPECT_EQ(tree.fast_path_revisions(), 1);
  const int64_t r = MustCommitSample(tree, theirs, PoseInput{3 * kMs, Pose(3)});
  EXPECT_EQ(tree.fast_path_revisions(), 1);
  EXPECT_EQ(tree.snapshot()->GetFrame("arm")->authority, "other");
  EXPECT_EQ((*tree.SnapshotAt(r))->event()->authority, "other");
  MustCommitSample(tree, theirs, PoseInput{4 * kMs, Pose(4)});
  EXPECT_EQ(tree.fast_path_revisions(), 2);
  MustCommitSample(tree, mine, PoseInput{5 * kMs, Pose(5)});
  EXPECT_EQ(tree.fast_path_revisions(), 2);
  EXPECT_EQ(tree.snapshot()->GetFrame("arm")->authority, "test");
  EXPECT_EQ(tree.snapshot()->GetFrame("arm")->samples.size(), 104u);
}

// The TTL clock: each sample is an arrival, so a frame receiving samples stays; when they stop
// it expires.
TEST(CommitSample, SamplesKeepATtlFrameAlive) {
  FakeClock clock;
  FrameTreeOptions options;
  options.clock = clock.AsFunction();
  FrameTree tree(options);
  PutFrame robot = Seeded("robot", "world", 100, clock.now - 99 * kMs, kMs);
  robot.ttl_ns = 5 * kMs;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()), robot));
  PreparedSample p("robot", "world", "test");
  for (int i = 1; i <= 5; ++i) {
    clock.now += 4 * kMs;
    MustCommitSample(tree, p, PoseInput{clock.now, Pose(i)});
    auto expired = tree.ExpireStale(clock.now + kMs);
    ASSERT_TRUE(expired.ok());
    EXPECT_EQ(*expired, nullptr);
  }
  EXPECT_EQ(tree.fast_path_revisions(), 5);
  EXPECT_EQ(tree.snapshot()->GetFrame("robot")->last_arrival_ns, clock.now);
  EXPECT_EQ(tree.snapshot()->GetFrame("robot")->ttl_ns, 5 * kMs);  // kept: the batch sets none
  auto expired = tree.ExpireStale(clock.now + 5 * kMs);
  ASSERT_TRUE(expired.ok());
  ASSERT_NE(*expired, nullptr);
  EXPECT_FALSE(tree.snapshot()->Contains("robot"));
  // And a sample after the expiry creates it again.
  clock.now += 10 * kMs;
  MustCommitSample(tree, p, PoseInput{clock.now, Pose(9)});
  auto rec = tree.snapshot()->GetFrame("robot");
  ASSERT_TRUE(rec.ok());
  EXPECT_EQ(rec->samples.size(), 1u);
  EXPECT_FALSE(rec->ttl_ns.has_value());  // a new frame: no TTL unless the batch sets one
}

}  // namespace
}  // namespace frametree
