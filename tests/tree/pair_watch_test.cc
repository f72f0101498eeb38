// Pair watches (pair_watch.cc).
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
using testing::FakeClock;
using testing::MustCommit;
using testing::Static;
using testing::Translation;

TEST(PairWatch, FiresOnPathEdgesAndPathChangesOnly) {
  FakeClock clock;
  FrameTreeOptions options;
  options.clock = clock.AsFunction();
  FrameTree tree(options);
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Static("a", "world", Translation(1, 0, 0)),
                         Static("b", "a", Translation(1, 0, 0)),
                         Static("c", "world", Translation(1, 0, 0)),
                         Static("off", "world", Translation(1, 0, 0))));
  PairWatch watch("c", "b");
  EXPECT_TRUE(watch.Changed(*tree.snapshot()));   // first look
  EXPECT_FALSE(watch.Changed(*tree.snapshot()));  // nothing new
  MustCommit(tree, Batch(Static("off", "world", Translation(2, 0, 0))));
  EXPECT_FALSE(watch.Changed(*tree.snapshot()));  // off the path
  MustCommit(tree, Batch(Static("world", "", Translation(5, 0, 0))));
  EXPECT_FALSE(watch.Changed(*tree.snapshot()));  // above the common ancestor
  MustCommit(tree, Batch(Static("a", "world", Translation(3, 0, 0))));
  EXPECT_TRUE(watch.Changed(*tree.snapshot()));  // an edge on the path
  MustCommit(tree, Batch(Static("b", "c", Translation(1, 0, 0))));
  EXPECT_TRUE(watch.Changed(*tree.snapshot()));  // re-parented: the path itself changed
  MustCommit(tree, Batch(DeleteFrame{"b", false}));
  EXPECT_TRUE(watch.Changed(*tree.snapshot()));  // gone
  EXPECT_FALSE(watch.Changed(*tree.snapshot()));
}

}  // namespace
}  // namespace frametree
