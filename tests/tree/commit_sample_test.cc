// FrameTree::CommitSample with a PreparedSample: the one-sample hot path. It must be exactly
// Commit(prepared.ToBatch(pose)): the same answers and errors, the same revisions, snapshots
// (also at older retained revisions) and change events. Each test checks which path was taken
// (FrameTree::fast_path_revisions) where that matters.
#include <atomic>
#include <cstring>
#include <map>
#include <string>
#include <thread>
#include <utility>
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
using testing::Static;
using testing::Translation;

constexpr TimeNs kMs = 1'000'000;

RigidTransform Pose(int i) {
  return RigidTransform::FromRotationTranslation(
      Quaternion::FromAxisAngle(Vector3(0, 0, 1), 0.01 * i), Vector3(i, 0.5 * i, 0));
}

// A dynamic frame with `n` samples at first, first + step, ...: its buffer then has room for
// about n / 4 more (a buffer grows by a quarter), so the next samples go in place.
PutFrame Seeded(std::string name, std::string parent, int n, TimeNs first, TimeNs step) {
  std::vector<std::pair<TimeNs, RigidTransform>> samples;
  for (int i = 0; i < n; ++i) samples.emplace_back(first + i * step, Pose(i));
  return Dynamic(std::move(name), std::move(parent), std::move(samples));
}

// Bit for bit.
bool Same(const RigidTransform& a, const RigidTransform& b) {
  return std::memcmp(&a.dual_quaternion(), &b.dual_quaternion(), sizeof(DualQuaternion)) == 0;
}

// Commits and fails the test on error; returns the new revision (-1 on error).
int64_t MustCommitSample(FrameTree& tree, PreparedSample& prepared, const PoseInput& pose) {
  absl::StatusOr<int64_t> r = tree.CommitSample(prepared, pose);
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? *r : -1;
}

::testing::AssertionResult SameRecord(const FrameRecord& a, const FrameRecord& b) {
  if (a.name != b.name || a.parent != b.parent || a.kind != b.kind ||
      a.modified_revision != b.modified_revision || a.last_arrival_ns != b.last_arrival_ns ||
      a.authority != b.authority || a.ttl_ns != b.ttl_ns ||
      a.history.window_ns != b.history.window_ns ||
      a.history.max_samples != b.history.max_samples || a.samples.size() != b.samples.size()) {
    return ::testing::AssertionFailure()
           << "records of '" << a.name << "' differ: modified " << a.modified_revision << " vs "
           << b.modified_revision << ", arrival " << a.last_arrival_ns << " vs "
           << b.last_arrival_ns << ", samples " << a.samples.size() << " vs " << b.samples.size()
           << ", authority '" << a.authority << "' vs '" << b.authority << "'";
  }
  for (std::size_t i = 0; i < a.samples.size(); ++i) {
    if (a.samples[i].stamp_ns != b.samples[i].stamp_ns ||
        !Same(a.samples[i].X_PC, b.samples[i].X_PC)) {
      return ::testing::AssertionFailure() << "sample " << i << " of '" << a.name << "' differs";
    }
  }
  return ::testing::AssertionSuccess();
}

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
