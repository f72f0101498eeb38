// FrameTree::ReplaySample: a recorded one-sample revision replayed in place when it extends its
// frame, through the general writer otherwise; either way exactly what Replay of the same
// event makes.
#include <map>
#include <optional>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "commit_sample_test_util.h"
#include "frametree/core/frame_tree.h"
#include "gtest/gtest.h"
#include "tree_test_util.h"

namespace frametree {
namespace {

using testing::Batch;
using testing::FakeClock;
using testing::HasCode;
using testing::kMs;
using testing::MustCommit;
using testing::Pose;
using testing::SameRecord;
using testing::Seeded;
using testing::Static;
using testing::WithClock;

// Two snapshots alike: revision, commit time, and every frame with its samples bit for bit.
::testing::AssertionResult SameSnapshot(const Snapshot& sa, const Snapshot& sb) {
  if (sa.revision() != sb.revision() || sa.commit_time_ns() != sb.commit_time_ns()) {
    return ::testing::AssertionFailure()
           << "revision " << sa.revision() << " vs " << sb.revision() << ", commit time "
           << sa.commit_time_ns() << " vs " << sb.commit_time_ns();
  }
  auto fa = sa.ListFrames("", true);
  auto fb = sb.ListFrames("", true);
  if (!fa.ok() || !fb.ok() || fa->size() != fb->size()) {
    return ::testing::AssertionFailure() << "the frame lists differ at " << sa.revision();
  }
  for (std::size_t i = 0; i < fa->size(); ++i) {
    ::testing::AssertionResult same = SameRecord((*fa)[i], (*fb)[i]);
    if (!same) return same << " at revision " << sa.revision();
  }
  return ::testing::AssertionSuccess();
}

// The two trees alike at every revision both retain (a slot appended in place later must stay
// hidden from the older snapshots), with the same change events.
::testing::AssertionResult SameTree(const FrameTree& a, const FrameTree& b) {
  if (a.revision() != b.revision() ||
      a.oldest_retained_revision() != b.oldest_retained_revision()) {
    return ::testing::AssertionFailure()
           << "revisions " << a.oldest_retained_revision() << ".." << a.revision() << " vs "
           << b.oldest_retained_revision() << ".." << b.revision();
  }
  for (int64_t r = a.oldest_retained_revision(); r <= a.revision(); ++r) {
    auto sa = a.SnapshotAt(r);
    auto sb = b.SnapshotAt(r);
    if (!sa.ok() || !sb.ok()) return ::testing::AssertionFailure() << "no snapshot at " << r;
    ::testing::AssertionResult same = SameSnapshot(**sa, **sb);
    if (!same) return same;
  }
  auto ea = a.ChangesSince(a.oldest_retained_revision());
  auto eb = b.ChangesSince(b.oldest_retained_revision());
  if (!ea.ok() || !eb.ok() || ea->size() != eb->size()) {
    return ::testing::AssertionFailure() << "the change events differ";
  }
  for (std::size_t i = 0; i < ea->size(); ++i) {
    const ChangeEvent& x = *(*ea)[i];
    const ChangeEvent& y = *(*eb)[i];
    bool same = x.revision == y.revision && x.commit_time_ns == y.commit_time_ns &&
                x.authority == y.authority && x.source == y.source &&
                x.changes.size() == y.changes.size() && x.batch.ops.size() == y.batch.ops.size();
    for (std::size_t k = 0; same && k < x.changes.size(); ++k) {
      same = x.changes[k].frame == y.changes[k].frame && x.changes[k].kind == y.changes[k].kind &&
             x.changes[k].parent == y.changes[k].parent;
    }
    if (!same) return ::testing::AssertionFailure() << "the events of " << x.revision << " differ";
  }
  return ::testing::AssertionSuccess();
}

// One sample of `frame` under `parent` from `authority`, as a recorded revision.
ChangeEvent SampleEvent(int64_t revision, TimeNs commit_time, const std::string& frame,
                        const std::string& parent, const std::string& authority,
                        std::optional<TimeNs> stamp, const RigidTransform& X) {
  ChangeEvent e;
  e.revision = revision;
  e.commit_time_ns = commit_time;
  e.authority = authority;
  e.batch = PreparedSample(frame, parent, authority).ToBatch(PoseInput{stamp, X});
  return e;
}

// Random one-sample revisions (in place, late, corrections, unstamped, another authority or
// parent, new frames, revision gaps), replayed into one copy by Replay and into another by
// ReplaySample with prepared samples kept per frame: the copies are alike at every revision,
// and most revisions took the in-place path.
TEST(ReplaySample, AgreesWithReplayAtEveryRevision) {
  FakeClock clock;  // the seed's commit time, alike in both
  FrameTreeOptions options = WithClock(clock);
  options.retained_revisions = 8;
  auto seed = [&](FrameTree& tree) {
    PutFrame cup = Seeded("cup", "table", 40, -39 * kMs, kMs);
    cup.history = HistoryLimits{30 * kMs, 6};  // trimmed on every append
    cup.ttl_ns = 500 * kMs;
    MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                           Static("table", "world", Pose(7)),
                           Seeded("arm", "world", 40, -39 * kMs, kMs), std::move(cup)));
  };
  FrameTree by_replay(options), by_sample(options);
  seed(by_replay);
  seed(by_sample);
  ASSERT_TRUE(SameTree(by_replay, by_sample));
  std::mt19937 rng(20261222);
  std::map<std::string, PreparedSample> prepared;
  const std::vector<std::string> frames = {"arm", "cup", "new_frame"};
  const std::vector<std::string> parents = {"world", "table"};
  int64_t revision = by_replay.revision();
  TimeNs commit = 1000 * kMs;
  TimeNs newest = 0;
  for (int i = 0; i < 400; ++i) {
    revision += 1 + (rng() % 10 == 0 ? 3 : 0);  // now and then a gap (an etcd-like history)
    commit += kMs;
    const std::string& frame = frames[rng() % 20 == 0 ? 2 : rng() % 2];
    const std::string& parent =
        rng() % 25 == 0 ? parents[rng() % 2] : (frame == "cup" ? "table" : "world");
    const std::string authority = rng() % 15 == 0 ? "other" : "test";
    std::optional<TimeNs> stamp;
    switch (rng() % 10) {
      case 0:
        stamp = newest - 3 * kMs;
        break;  // late: inserted among the samples
      case 1:
        stamp = newest;
        break;  // a correction of the newest, or a new sample
      case 2:
        newest = commit;
        break;  // unstamped: the commit time
      default:
        stamp = newest = commit;
    }
    const ChangeEvent e = SampleEvent(revision, commit, frame, parent, authority, stamp, Pose(i));
    absl::Status replayed = by_replay.Replay(e, /*allow_gap=*/true);
    auto [it, added] = prepared.try_emplace(frame, frame, parent, authority);
    if (it->second.parent() != parent || it->second.authority() != authority) {
      it->second = PreparedSample(frame, parent, authority);
    }
    absl::Status sampled = by_sample.ReplaySample(it->second, PoseInput{stamp, Pose(i)}, revision,
                                                  commit, /*allow_gap=*/true);
    ASSERT_EQ(replayed.code(), sampled.code())
        << "revision " << revision << ": " << replayed << " vs " << sampled;
    if (!replayed.ok()) {
      revision = by_replay.revision();  // (a late sample before the window: nothing applied)
      continue;
    }
    ASSERT_TRUE(SameTree(by_replay, by_sample)) << "at revision " << revision;
    auto events = by_sample.ChangesSince(by_sample.revision() - 1);
    ASSERT_TRUE(events.ok());
    ASSERT_EQ(events->size(), 1u);
    EXPECT_EQ((*events)[0]->authority, authority);
    ASSERT_EQ((*events)[0]->changes.size(), 1u);
    EXPECT_EQ((*events)[0]->changes[0].frame, frame);
  }
  EXPECT_GT(by_sample.fast_path_revisions(), 150);
}

TEST(ReplaySample, RefusesWhatReplayRefuses) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Seeded("arm", "world", 10, 0, kMs)));
  const int64_t at = tree.revision();
  PreparedSample arm("arm", "world", "test");
  const PoseInput pose{20 * kMs, Pose(1)};
  EXPECT_TRUE(HasCode(tree.ReplaySample(arm, pose, at, 5 * kMs),
                      absl::StatusCode::kFailedPrecondition, "cannot replay revision"));
  EXPECT_TRUE(HasCode(tree.ReplaySample(arm, pose, at + 2, 5 * kMs),
                      absl::StatusCode::kFailedPrecondition, "cannot replay revision"));
  PreparedSample orphan("orphan", "nowhere", "test");
  EXPECT_TRUE(HasCode(tree.ReplaySample(orphan, pose, at + 1, 5 * kMs), absl::StatusCode::kNotFound,
                      "nowhere"));
  EXPECT_EQ(tree.revision(), at);
  ASSERT_TRUE(tree.Stage(Batch(Static("staged", "world", Pose(2)))).ok());
  EXPECT_TRUE(HasCode(tree.ReplaySample(arm, pose, at + 2, 5 * kMs),
                      absl::StatusCode::kFailedPrecondition, "staged"));
  tree.DiscardStaged();
  ASSERT_TRUE(tree.ReplaySample(arm, pose, at + 2, 5 * kMs, /*allow_gap=*/true).ok());
  EXPECT_EQ(tree.revision(), at + 2);
  EXPECT_EQ(tree.snapshot()->commit_time_ns(), 5 * kMs);
  EXPECT_EQ(tree.fast_path_revisions(), 1);
}

}  // namespace
}  // namespace frametree
