// TTL expiry (expiry.cc).
#include <string>
#include <vector>

#include "frametree/core/frame_tree.h"
#include "gtest/gtest.h"
#include "tree_test_util.h"

namespace frametree {
namespace {

using testing::Batch;
using testing::Dynamic;
using testing::FakeClock;
using testing::MustCommit;
using testing::Static;
using testing::Translation;
using testing::WithClock;

constexpr TimeNs kSec = 1'000'000'000;

// ---- TTL ----

TEST(FrameTreeTtl, StaleDynamicFrameIsDeletedAsItsOwnRevision) {
  FakeClock clock;
  clock.now = 100 * kSec;
  FrameTree tree(WithClock(clock));
  PutFrame d = Dynamic("robot", "world", {{100 * kSec, Translation(1, 0, 0)}});
  d.ttl_ns = 5 * kSec;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()), d,
                         Static("robot/camera", "robot", Translation(0, 0, 1)),
                         Dynamic("no_ttl", "world", {{100 * kSec, Translation(2, 0, 0)}})));
  // Nothing is stale yet: no revision.
  auto none = tree.ExpireStale(104 * kSec);
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(*none, nullptr);
  EXPECT_EQ(tree.revision(), 1);
  // A new sample (arrival at commit time 103 s) restarts the clock.
  clock.now = 103 * kSec;
  MustCommit(tree, Batch(Dynamic("robot", "world", {{103 * kSec, Translation(1, 1, 0)}})));
  none = tree.ExpireStale(107 * kSec);
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(*none, nullptr);
  auto expired = tree.ExpireStale(108 * kSec);
  ASSERT_TRUE(expired.ok()) << expired.status();
  ASSERT_NE(*expired, nullptr);
  EXPECT_EQ((*expired)->revision, 3);
  EXPECT_EQ((*expired)->source, EventSource::kExpiry);
  ASSERT_EQ((*expired)->changes.size(), 2u);
  for (const FrameChange& c : (*expired)->changes) EXPECT_EQ(c.kind, ChangeKind::kExpired);
  auto snap = tree.snapshot();
  EXPECT_FALSE(snap->Contains("robot"));
  EXPECT_FALSE(snap->Contains("robot/camera"));
  EXPECT_TRUE(snap->Contains("no_ttl"));
  // TTL 0 removes it.
  PutFrame clear = Dynamic("no_ttl", "world", {});
  clear.ttl_ns = 2 * kSec;
  MustCommit(tree, Batch(clear));
  clear.ttl_ns = 0;
  MustCommit(tree, Batch(clear));
  auto later = tree.ExpireStale(1000 * kSec);
  ASSERT_TRUE(later.ok());
  EXPECT_EQ(*later, nullptr);
}

// The sweep visits only the frames with a TTL, a set each write keeps up to date: TTLs set,
// removed, on frames created, deleted (their ids reused), retyped, and restored.
TEST(FrameTreeTtl, TheSweepFindsExactlyTheFramesWithATtlAfterEveryKindOfChange) {
  FakeClock clock;
  clock.now = 100 * kSec;
  FrameTree tree(WithClock(clock));
  const auto with_ttl = [](std::string name, TimeNs ttl) {
    PutFrame d = Dynamic(std::move(name), "world", {{100 * kSec, Translation(1, 0, 0)}});
    d.ttl_ns = ttl;
    return d;
  };
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()), with_ttl("a", kSec),
                         Dynamic("b", "world", {{100 * kSec, Translation(2, 0, 0)}}),
                         with_ttl("c", kSec), with_ttl("e", kSec)));
  // a: TTL removed; b: TTL set; c: deleted, then d created (taking c's id) with a TTL; e:
  // made static (which drops its TTL).
  PutFrame a = Dynamic("a", "world", {});
  a.ttl_ns = 0;
  PutFrame b = Dynamic("b", "world", {});
  b.ttl_ns = kSec;
  MustCommit(tree, Batch(a, b));
  MustCommit(tree, Batch(DeleteFrame{"c", false}));
  MustCommit(tree, Batch(with_ttl("d", kSec), Static("e", "world", Translation(0, 0, 1))));
  auto expired = tree.ExpireStale(200 * kSec);
  ASSERT_TRUE(expired.ok()) << expired.status();
  ASSERT_NE(*expired, nullptr);
  std::vector<std::string> gone;
  for (const FrameChange& c : (*expired)->changes) gone.push_back(c.frame);
  EXPECT_EQ(gone, (std::vector<std::string>{"b", "d"}));
  EXPECT_TRUE(tree.snapshot()->Contains("a"));
  EXPECT_TRUE(tree.snapshot()->Contains("e"));
  // A restored tree sweeps its restored TTL frames.
  auto records = tree.snapshot()->ListFrames("", true);
  ASSERT_TRUE(records.ok());
  FrameRecord f;
  f.name = "f";
  f.parent = "world";
  f.kind = FrameKind::kDynamic;
  f.samples = {Sample{100 * kSec, Translation(3, 0, 0)}};
  f.ttl_ns = kSec;
  f.last_arrival_ns = 100 * kSec;
  records->push_back(f);
  auto restored = FrameTree::Restore(WithClock(clock), 10, 100 * kSec, *records);
  ASSERT_TRUE(restored.ok()) << restored.status();
  auto swept = (*restored)->ExpireStale(200 * kSec);
  ASSERT_TRUE(swept.ok()) << swept.status();
  ASSERT_NE(*swept, nullptr);
  ASSERT_EQ((*swept)->changes.size(), 1u);
  EXPECT_EQ((*swept)->changes[0].frame, "f");
}

}  // namespace
}  // namespace frametree
