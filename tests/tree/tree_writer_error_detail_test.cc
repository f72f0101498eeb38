// The structured detail a refused write fills beside its status: the operation, its pose, the
// part at fault, the frame the error is about and the reason (tree_writer.cc).
#include <string>

#include "frametree/core/error_detail.h"
#include "frametree/core/frame_tree.h"
#include "gtest/gtest.h"
#include "tree_test_util.h"

namespace frametree {
namespace {

using testing::Batch;
using testing::Dynamic;
using testing::MustCommit;
using testing::Static;
using testing::Translation;
using Field = ErrorDetail::Field;

MoveFrame Move(std::string name) {
  MoveFrame m;
  m.name = std::move(name);
  return m;
}

constexpr TimeNs kSec = 1'000'000'000;
const RigidTransform kI = RigidTransform::Identity();

// Commits `batch` expecting `code`; returns the detail the commit filled.
ErrorDetail Refused(FrameTree& tree, WriteBatch batch, absl::StatusCode code) {
  ErrorDetail detail;
  const int64_t before = tree.revision();
  absl::Status s = tree.Commit(std::move(batch), &detail).status();
  EXPECT_EQ(s.code(), code) << s;
  EXPECT_EQ(tree.revision(), before);
  return detail;
}

// The status's message is the core field name followed by the detail's reason.
std::string MessageOf(FrameTree& tree, WriteBatch batch) {
  return std::string(tree.Commit(std::move(batch)).status().message());
}

// world <- a <- b.
void AddWorldAB(FrameTree& tree) {
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Static("a", "world", Translation(1, 0, 0)),
                         Static("b", "a", Translation(0, 1, 0))));
}

TEST(WriteErrorDetail, InvalidNameNamesTheOperationAndItsName) {
  FrameTree tree;
  AddWorldAB(tree);
  auto batch = [] { return Batch(Static("c", "world", kI), Static("bad//name", "world", kI)); };
  ErrorDetail d = Refused(tree, batch(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(d.op, 1u);
  EXPECT_FALSE(d.pose.has_value());
  EXPECT_EQ(d.field, Field::kName);
  EXPECT_EQ(d.frame, "bad//name");
  EXPECT_EQ(d.reason, ": frame name 'bad//name' contains '//'");
  EXPECT_EQ(MessageOf(tree, batch()), "ops[1].name" + d.reason);
}

TEST(WriteErrorDetail, InvalidParentNameIsAboutTheFrame) {
  FrameTree tree;
  AddWorldAB(tree);
  ErrorDetail d = Refused(tree, Batch(Static("c", "/abs", kI)), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(d.op, 0u);
  EXPECT_EQ(d.field, Field::kParent);
  EXPECT_EQ(d.frame, "c");
  EXPECT_EQ(d.reason, ": frame name '/abs' starts with '/'");
}

TEST(WriteErrorDetail, MissingParentIsAboutTheParent) {
  FrameTree tree;
  AddWorldAB(tree);
  auto batch = [] { return Batch(Static("c", "world", kI), Static("d", "nowhere", kI)); };
  ErrorDetail d = Refused(tree, batch(), absl::StatusCode::kNotFound);
  EXPECT_EQ(d.op, 1u);
  EXPECT_EQ(d.field, Field::kParent);
  EXPECT_EQ(d.frame, "nowhere");
  EXPECT_EQ(MessageOf(tree, batch()), "ops[1].parent" + d.reason);
  EXPECT_EQ(d.reason, ": parent frame 'nowhere' of frame 'd' does not exist");
}

TEST(WriteErrorDetail, StaticFrameRulesNameTheOperationOrItsPose) {
  FrameTree tree;
  AddWorldAB(tree);
  PutFrame two = Static("c", "world", kI);
  two.poses.push_back(two.poses[0]);
  ErrorDetail d = Refused(tree, Batch(two), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(d.op, 0u);
  EXPECT_EQ(d.field, Field::kNone);
  EXPECT_EQ(d.frame, "c");
  EXPECT_EQ(d.reason, " (frame 'c'): a static frame takes at most one pose in 'poses', got 2");

  PutFrame no_pose = Static("c", "world", kI);
  no_pose.poses.clear();
  auto batch = [&] { return Batch(Static("e", "world", kI), no_pose); };
  d = Refused(tree, batch(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(d.op, 1u);
  EXPECT_EQ(d.field, Field::kPose);
  EXPECT_FALSE(d.pose.has_value());
  EXPECT_EQ(MessageOf(tree, batch()), "ops[1].pose" + d.reason);

  PutFrame ttl = Static("c", "world", kI);
  ttl.ttl_ns = kSec;
  d = Refused(tree, Batch(ttl), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(d.field, Field::kNone);
  EXPECT_EQ(d.reason, " (frame 'c'): ttl_ns applies to dynamic frames only");
}

TEST(WriteErrorDetail, BadHistoryLimitsNameTheFrame) {
  FrameTree tree;
  AddWorldAB(tree);
  PutFrame d0 = Dynamic("d", "world", {});
  d0.history = HistoryLimits{0, 10};
  auto batch = [&] { return Batch(d0); };
  ErrorDetail d = Refused(tree, batch(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(d.op, 0u);
  EXPECT_EQ(d.field, Field::kNone);
  EXPECT_EQ(d.frame, "d");
  EXPECT_EQ(d.reason, " (frame 'd'): history.window_ns must be > 0, got 0");
  EXPECT_EQ(MessageOf(tree, batch()), "ops[0]" + d.reason);
}

TEST(WriteErrorDetail, SelfParentAndCycleAreAboutTheFrame) {
  FrameTree tree;
  AddWorldAB(tree);
  ErrorDetail d = Refused(tree, Batch(Static("c", "c", kI)), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(d.op, 0u);
  EXPECT_EQ(d.field, Field::kNone);
  EXPECT_EQ(d.frame, "c");
  EXPECT_EQ(d.reason, " (frame 'c'): a frame cannot be its own parent");
  d = Refused(tree, Batch(Static("a", "b", kI)), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(d.frame, "a");
  EXPECT_EQ(d.reason,
            " (frame 'a'): re-parenting under 'b' would make a cycle: 'b' is a descendant of 'a'");
}

TEST(WriteErrorDetail, SampleOlderThanTheWindowNamesItsPose) {
  FrameTree tree;
  AddWorldAB(tree);
  PutFrame d0 = Dynamic("d", "world", {{20 * kSec, Translation(0, 0, 0)}});
  d0.history = HistoryLimits{5 * kSec, 100};
  MustCommit(tree, Batch(d0));
  auto batch = [] {
    return Batch(
        Static("c", "world", kI),
        Dynamic("d", "world", {{21 * kSec, Translation(0, 0, 0)}, {kSec, Translation(0, 0, 0)}}));
  };
  ErrorDetail d = Refused(tree, batch(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(d.op, 1u);
  EXPECT_EQ(d.pose, 1u);
  EXPECT_EQ(d.field, Field::kNone);
  EXPECT_EQ(d.frame, "d");
  EXPECT_EQ(MessageOf(tree, batch()), "ops[1].poses[1]" + d.reason);
  EXPECT_NE(d.reason.find("window_ns = 5000000000"), std::string::npos) << d.reason;
}

TEST(WriteErrorDetail, MoveErrorsNameTheOperation) {
  FrameTree tree;
  AddWorldAB(tree);
  MustCommit(tree, Batch(Dynamic("d", "world", {})));
  ErrorDetail d = Refused(tree, Batch(Move("ghost")), absl::StatusCode::kNotFound);
  EXPECT_EQ(d.op, 0u);
  EXPECT_EQ(d.field, Field::kName);
  EXPECT_EQ(d.frame, "ghost");
  EXPECT_EQ(d.reason, ": frame 'ghost' to move does not exist");
  d = Refused(tree, Batch(Move("d")), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(d.field, Field::kNone);
  EXPECT_EQ(d.frame, "d");
  EXPECT_EQ(d.reason, ": dynamic frame 'd' has no sample to move");
}

TEST(WriteErrorDetail, DeleteWithChildrenSetsItsExampleApart) {
  FrameTree tree;
  AddWorldAB(tree);
  auto batch = [] { return Batch(DeleteFrame{"b", false}, DeleteFrame{"world", false}); };
  ErrorDetail d = Refused(tree, batch(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(d.op, 1u);
  EXPECT_EQ(d.field, Field::kNone);
  EXPECT_EQ(d.frame, "world");
  EXPECT_EQ(d.example_frame, "a");
  EXPECT_EQ(d.Reason(false),
            ": frame 'world' has 1 child frame(s); set recursive to delete its "
            "subtree");
  EXPECT_EQ(d.Reason(true),
            ": frame 'world' has 1 child frame(s) (e.g. 'a'); set recursive to "
            "delete its subtree");
  EXPECT_EQ(MessageOf(tree, batch()), "ops[1]" + d.Reason(true));

  d = Refused(tree, Batch(DeleteFrame{"ghost", false}), absl::StatusCode::kNotFound);
  EXPECT_EQ(d.field, Field::kName);
  EXPECT_EQ(d.frame, "ghost");
  EXPECT_TRUE(d.example_frame.empty());
  EXPECT_EQ(d.Reason(true), d.reason);
}

TEST(WriteErrorDetail, ErrorsOfNoOperationLeaveItEmpty) {
  FrameTree tree;
  AddWorldAB(tree);
  WriteBatch stale = Batch(Static("c", "world", kI));
  stale.expected_revision = 7;
  ErrorDetail d = Refused(tree, stale, absl::StatusCode::kAborted);
  EXPECT_FALSE(d.op.has_value());
  EXPECT_TRUE(d.frame.empty());
  EXPECT_TRUE(d.reason.empty());
}

TEST(WriteErrorDetail, StageAndCommitSampleFillItToo) {
  FrameTree tree;
  AddWorldAB(tree);
  ErrorDetail staged;
  EXPECT_FALSE(tree.Stage(Batch(Static("c", "nowhere", kI)), &staged).ok());
  EXPECT_EQ(staged.op, 0u);
  EXPECT_EQ(staged.field, Field::kParent);
  EXPECT_EQ(staged.frame, "nowhere");

  ErrorDetail sampled;
  PreparedSample prepared("d", "nowhere");
  EXPECT_FALSE(tree.CommitSample(prepared, PoseInput{kSec, Translation(0, 0, 0)}, &sampled).ok());
  EXPECT_EQ(sampled.op, 0u);
  EXPECT_EQ(sampled.field, Field::kParent);
  EXPECT_EQ(sampled.frame, "nowhere");
}

}  // namespace
}  // namespace frametree
