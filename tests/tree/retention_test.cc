// Retention of the last K revisions and the reuse of evicted snapshots and events
// (retention.cc).
#include <atomic>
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
using testing::HasCode;
using testing::MustCommit;
using testing::NearPoint;
using testing::Static;
using testing::Translation;

constexpr TimeNs kMs = 1'000'000;

constexpr TimeNs kT0 = 1'000'000'000;

RigidTransform Pose(int i) {
  return RigidTransform::FromRotationTranslation(
      Quaternion::FromAxisAngle(Vector3(0, 0, 1), 0.01 * i), Vector3(i, 0.5 * i, 0));
}

// "world" with the dynamic frames "arm" and "leg" (one sample each, at kT0).
void Build(FrameTree& tree) {
  MustCommit(tree, Batch(Static("world", "", Translation(0, 0, 0)),
                         Dynamic("arm", "world", {{kT0, Pose(0)}}),
                         Dynamic("leg", "world", {{kT0, Pose(0)}})));
}

// What an event says, copied out.
struct EventCopy {
  int64_t revision = 0;
  std::string authority;
  std::vector<std::string> changed;  // frame names, in order
  std::vector<std::string> parents;
  std::vector<TimeNs> stamps;  // the first pose stamp of each op
};

EventCopy Copy(const ChangeEvent& e) {
  EventCopy c;
  c.revision = e.revision;
  c.authority = e.authority;
  for (const FrameChange& ch : e.changes) {
    c.changed.push_back(ch.frame);
    c.parents.push_back(ch.parent);
  }
  for (const FrameOp& op : e.batch.ops) {
    c.stamps.push_back(std::get<PutFrame>(op).poses.at(0).stamp_ns.value_or(-1));
  }
  return c;
}

bool operator==(const EventCopy& a, const EventCopy& b) {
  return a.revision == b.revision && a.authority == b.authority && a.changed == b.changed &&
         a.parents == b.parents && a.stamps == b.stamps;
}

// Batch i: samples at kT0 + i ms for "arm", and for "leg" too when i % 3 == 0 (so a reused
// event's change list is sometimes longer, sometimes shorter than the new batch's).
WriteBatch Tick(int i) {
  const TimeNs t = kT0 + i * kMs;
  if (i % 3 == 0) {
    return Batch(Dynamic("arm", "world", {{t, Pose(i)}}), Dynamic("leg", "world", {{t, Pose(i)}}));
  }
  return Batch(Dynamic("arm", "world", {{t, Pose(i)}}));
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

TEST(Recycle, HeldSnapshotsAndEventsStayIntactWhileOthersAreReused) {
  FrameTreeOptions options;
  options.retained_revisions = 4;
  FrameTree tree(options);
  Build(tree);
  // Revision 2..: fast appends. Hold revision 6's snapshot, and revision 7's event as the
  // caller of Commit got it (its snapshot is not held).
  std::shared_ptr<const Snapshot> held_snap;
  std::shared_ptr<const ChangeEvent> held_event;
  EventCopy snap_event_then, event_then;
  absl::StatusOr<FrameRecord> arm_then;
  for (int i = 1; i <= 200; ++i) {
    absl::StatusOr<std::shared_ptr<const ChangeEvent>> e = tree.Commit(Tick(i));
    ASSERT_TRUE(e.ok()) << e.status();
    ASSERT_EQ((*e)->revision, i + 1);
    // Every event, reused or new, says exactly what its batch did.
    const EventCopy got = Copy(**e);
    EXPECT_EQ(got.changed.size(), i % 3 == 0 ? 2u : 1u) << "revision " << i + 1;
    EXPECT_EQ(got.changed.size(), got.stamps.size());
    EXPECT_EQ(got.changed.at(0), "arm");
    EXPECT_EQ(got.parents.at(0), "world");
    EXPECT_EQ(got.stamps.at(0), kT0 + i * kMs);
    EXPECT_EQ(got.authority, "test");
    if (i == 5) {
      held_snap = tree.snapshot();
      ASSERT_EQ(held_snap->revision(), 6);
      snap_event_then = Copy(*held_snap->event());
      arm_then = held_snap->GetFrame("arm", true);
      ASSERT_TRUE(arm_then.ok());
    }
    if (i == 6) {
      held_event = *e;
      event_then = Copy(*held_event);
    }
  }
  EXPECT_GT(tree.fast_path_revisions(), 150);
  // Most evicted revisions were reused (nobody held them)...
  EXPECT_GT(tree.recycled_snapshots(), 150);
  EXPECT_GT(tree.recycled_events(), 150);
  // ...but not the held ones: they read what they read then.
  EXPECT_EQ(held_snap->revision(), 6);
  ASSERT_NE(held_snap->event(), nullptr);
  EXPECT_TRUE(Copy(*held_snap->event()) == snap_event_then);
  absl::StatusOr<FrameRecord> arm_now = held_snap->GetFrame("arm", true);
  ASSERT_TRUE(arm_now.ok());
  ASSERT_EQ(arm_now->samples.size(), arm_then->samples.size());
  EXPECT_EQ(arm_now->samples.back().stamp_ns, kT0 + 5 * kMs);
  EXPECT_EQ(arm_now->modified_revision, 6);
  absl::StatusOr<LookupResult> latest = held_snap->Lookup("world", "arm");
  ASSERT_TRUE(latest.ok());
  EXPECT_TRUE(latest->X_TS.IsApprox(Pose(5), 1e-12, 1e-12));
  EXPECT_EQ(held_event->revision, 7);
  EXPECT_TRUE(Copy(*held_event) == event_then);
  // The retained change feed is whole and in order.
  absl::StatusOr<std::vector<std::shared_ptr<const ChangeEvent>>> feed =
      tree.ChangesSince(tree.oldest_retained_revision());
  ASSERT_TRUE(feed.ok()) << feed.status();
  ASSERT_EQ(feed->size(), 3u);
  for (std::size_t k = 0; k < feed->size(); ++k) {
    const int i = 198 + static_cast<int>(k);
    const EventCopy got = Copy(*(*feed)[k]);
    EXPECT_EQ(got.revision, i + 1);
    EXPECT_EQ(got.changed.size(), i % 3 == 0 ? 2u : 1u);
    EXPECT_EQ(got.stamps.at(0), kT0 + i * kMs);
  }
}

TEST(Recycle, NothingIsReusedWhileEveryRevisionIsHeld) {
  FrameTreeOptions options;
  options.retained_revisions = 2;
  FrameTree tree(options);
  std::vector<std::shared_ptr<const Snapshot>> held_first{tree.snapshot()};  // revision 0
  Build(tree);
  held_first.push_back(tree.snapshot());  // revision 1
  std::vector<std::shared_ptr<const Snapshot>> held;
  std::vector<EventCopy> then;
  for (int i = 1; i <= 40; ++i) {
    MustCommit(tree, Tick(i));
    held.push_back(tree.snapshot());
    then.push_back(Copy(*held.back()->event()));
  }
  EXPECT_EQ(tree.recycled_snapshots(), 0);
  EXPECT_EQ(tree.recycled_events(), 0);
  for (std::size_t k = 0; k < held.size(); ++k) {
    EXPECT_EQ(held[k]->revision(), static_cast<int64_t>(k) + 2);
    EXPECT_TRUE(Copy(*held[k]->event()) == then[k]) << "revision " << k + 2;
    auto newest = held[k]->NewestSample("arm");
    ASSERT_TRUE(newest.has_value());
    EXPECT_EQ(newest->stamp_ns, kT0 + (static_cast<TimeNs>(k) + 1) * kMs);
  }
  // Once let go, evicted revisions are reused again.
  held.clear();
  held_first.clear();
  for (int i = 41; i <= 50; ++i) MustCommit(tree, Tick(i));
  EXPECT_GT(tree.recycled_snapshots(), 0);
  EXPECT_GT(tree.recycled_events(), 0);
}

// Readers take the newest snapshot and its event, read them for a while and let go, while the
// writer commits with a window of 2, so the objects they just dropped are reused at once.
// Every reading must be of one revision; run under ThreadSanitizer, it also checks that the
// reuse is ordered after the readers' last accesses.
TEST(Recycle, ReadersDroppingRevisionsWhileTheWriterReusesThem) {
  FrameTreeOptions options;
  options.retained_revisions = 2;
  FrameTree tree(options);
  Build(tree);
  std::atomic<bool> stop{false};
  std::atomic<int64_t> reads{0};
  std::atomic<int64_t> bad{0};
  auto reader = [&] {
    while (!stop.load(std::memory_order_relaxed)) {
      std::shared_ptr<const Snapshot> snap = tree.snapshot();
      std::shared_ptr<const ChangeEvent> event = snap->event();
      const int64_t r = snap->revision();
      if (r < 2) continue;
      const int i = static_cast<int>(r - 1);
      for (int k = 0; k < 3; ++k) {
        const EventCopy c = Copy(*event);
        auto newest = snap->NewestSample("arm");
        if (c.revision != r || c.changed.size() != (i % 3 == 0 ? 2u : 1u) ||
            c.changed.at(0) != "arm" || c.stamps.at(0) != kT0 + i * kMs || !newest ||
            newest->stamp_ns != kT0 + i * kMs) {
          bad.fetch_add(1);
        }
        reads.fetch_add(1, std::memory_order_relaxed);
      }
    }
  };
  std::thread a(reader), b(reader);
  // 3,000 commits take a few milliseconds, which a loaded machine may spend before the readers
  // are scheduled at all: go on committing (bounded) until they have read something.
  int i = 1;
  for (; i <= 3000; ++i) MustCommit(tree, Tick(i));
  for (const absl::Time end = absl::Now() + absl::Seconds(10);
       reads.load() < 100 && absl::Now() < end; ++i) {
    MustCommit(tree, Tick(i));
  }
  stop = true;
  a.join();
  b.join();
  EXPECT_EQ(bad.load(), 0);
  EXPECT_GT(reads.load(), 0);
  EXPECT_GT(tree.recycled_snapshots(), 0);
}

}  // namespace
}  // namespace frametree
