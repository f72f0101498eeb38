// Snapshot reads: frames and listings (snapshot_reads.cc).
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
using testing::HasCode;
using testing::MustCommit;
using testing::Static;
using testing::Translation;

TEST(Snapshots, ListAndGetFramesAreConsistent) {
  FrameTree tree;
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Static("b", "world", Translation(1, 0, 0)),
                         Static("a", "b", Translation(1, 0, 0)),
                         Static("other", "", RigidTransform::Identity())));
  auto all = tree.snapshot()->ListFrames();
  ASSERT_TRUE(all.ok());
  std::vector<std::string> names;
  for (const auto& r : *all) names.push_back(r.name);
  EXPECT_EQ(names, (std::vector<std::string>{"a", "b", "other", "world"}));
  auto sub = tree.snapshot()->ListFrames("b");
  ASSERT_TRUE(sub.ok());
  ASSERT_EQ(sub->size(), 2u);
  EXPECT_EQ((*sub)[0].name, "a");
  EXPECT_EQ((*sub)[0].parent, "b");
  EXPECT_EQ((*sub)[0].depth, 2);
  EXPECT_TRUE(HasCode(tree.snapshot()->ListFrames("zzz").status(), absl::StatusCode::kNotFound));
  EXPECT_TRUE(
      HasCode(tree.snapshot()->GetFrame("zzz").status(), absl::StatusCode::kNotFound, "'zzz'"));
}

}  // namespace
}  // namespace frametree
