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

}  // namespace
}  // namespace frametree
