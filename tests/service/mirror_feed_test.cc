// The mirror feed on a FrameTree, without a channel: snapshot parts bounded in bytes (a long
// history in pieces, a frame without samples never lost at a part's end), and the events of
// revisions a copy cannot derive from the samples written (limits set and restored in one
// batch), or whose frames enter and leave a subtree through a frame the caller may not read.
#include "server/mirror_feed.h"

#include <memory>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "server/auth.h"

namespace frametree::server {
namespace {

constexpr TimeNs kMs = 1'000'000;

RigidTransform X(double x) { return RigidTransform::FromTranslation({x, 0, 0}); }

PutFrame Dynamic(std::string name, std::string parent, int samples, TimeNs t0 = 1'000 * kMs) {
  PutFrame put;
  put.name = std::move(name);
  put.parent = std::move(parent);
  put.kind = FrameKind::kDynamic;
  for (int k = 0; k < samples; ++k) put.poses.push_back(PoseInput{t0 + k * kMs, X(k)});
  return put;
}

PutFrame Static(std::string name, std::string parent) {
  PutFrame put;
  put.name = std::move(name);
  put.parent = std::move(parent);
  put.poses.push_back(PoseInput{std::nullopt, X(1)});
  return put;
}

std::shared_ptr<const ChangeEvent> Commit(FrameTree& tree, std::vector<FrameOp> ops) {
  WriteBatch batch;
  batch.ops = std::move(ops);
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> event = tree.Commit(std::move(batch));
  EXPECT_TRUE(event.ok()) << event.status();
  return event.ok() ? *event : nullptr;
}

TEST(MirrorFeedTest, AFrameThatDoesNotFitEndsThePartEvenWithoutSamples) {
  FrameTree tree;
  Commit(tree, {Static("world", ""), Dynamic("big", "world", 8), Dynamic("empty", "world", 0)});
  const std::shared_ptr<const Snapshot> snap = tree.snapshot();
  const FrameRecord big = *snap->GetFrame("big", true);
  const FrameRecord empty = *snap->GetFrame("empty", true);
  const StreamView view{"", Caller()};
  v1::WatchTreeEvent part;
  size_t next = 0, bytes = 0;
  ASSERT_TRUE(AppendSnapshotFrame(big, view, 100'000, &next, &bytes, &part));
  // The part is as full as it may be: the frame without samples does not go in, and says so.
  const size_t full = bytes + 5;
  EXPECT_FALSE(AppendSnapshotFrame(empty, view, full, &next, &bytes, &part));
  EXPECT_EQ(part.changes_size(), 1);
  EXPECT_EQ(next, 0u);
  v1::WatchTreeEvent second;
  size_t bytes2 = 0;
  EXPECT_TRUE(AppendSnapshotFrame(empty, view, full, &next, &bytes2, &second));
  ASSERT_EQ(second.changes_size(), 1);
  EXPECT_EQ(second.changes(0).frame().name(), "empty");
  EXPECT_TRUE(second.changes(0).full());
  EXPECT_EQ(second.changes(0).history_size(), 0);
}

TEST(MirrorFeedTest, ALongHistoryGoesInBoundedPiecesThatAddUpToIt) {
  FrameTree tree;
  PutFrame longer = Dynamic("long", "", 9'000);
  longer.history = HistoryLimits{kDefaultHistoryWindowNs, 10'000};
  Commit(tree, {longer});
  const FrameRecord frame = *tree.snapshot()->GetFrame("long", true);
  const StreamView view{"", Caller()};
  constexpr size_t kPart = 64 << 10;
  size_t next = 0;
  std::vector<TimeNs> stamps;
  int parts = 0;
  for (bool done = false; !done && parts < 100; ++parts) {
    v1::WatchTreeEvent part;
    size_t bytes = 0;
    done = AppendSnapshotFrame(frame, view, kPart, &next, &bytes, &part);
    EXPECT_LE(part.ByteSizeLong(), kPart);
    ASSERT_EQ(part.changes_size(), 1);
    EXPECT_EQ(part.changes(0).history_continues(), !done);
    for (const v1::StoredSample& s : part.changes(0).history()) stamps.push_back(s.stamp_ns());
  }
  EXPECT_GE(parts, 3);
  ASSERT_EQ(stamps.size(), frame.samples.size());
  for (size_t i = 0; i < stamps.size(); ++i) EXPECT_EQ(stamps[i], frame.samples[i].stamp_ns);
}

TEST(MirrorFeedTest, LimitsSetAndRestoredInOneBatchSendTheHistoryWhole) {
  FrameTree tree;
  Commit(tree, {Dynamic("arm", "", 10)});
  PutFrame trim = Dynamic("arm", "", 0);
  trim.history = HistoryLimits{kDefaultHistoryWindowNs, 2};
  PutFrame restore = Dynamic("arm", "", 0);
  restore.history = HistoryLimits{kDefaultHistoryWindowNs, kDefaultMaxSamples};
  std::shared_ptr<const ChangeEvent> event = Commit(tree, {trim, restore});
  ASSERT_NE(event, nullptr);
  v1::WatchTreeEvent out;
  ASSERT_TRUE(MirrorEvent(*event, tree.SnapshotAt(event->revision - 1)->get(),
                          **tree.SnapshotAt(event->revision), StreamView{"", Caller()}, &out));
  ASSERT_EQ(out.changes_size(), 1);
  EXPECT_TRUE(out.changes(0).full());
  EXPECT_EQ(out.changes(0).history_size(), 2);  // what the trim left, not the 10 before
  EXPECT_TRUE(out.changes(0).frame().has_pose());

  // A plain append (and a move) is sent as the samples written, as stored.
  MoveFrame move;
  move.name = "arm";
  move.delta = X(0.5);
  move.stamp_ns = 2'000 * kMs;
  event = Commit(tree, {Dynamic("arm", "", 1, 1'500 * kMs), move});
  v1::WatchTreeEvent append;
  ASSERT_TRUE(MirrorEvent(*event, tree.SnapshotAt(event->revision - 1)->get(),
                          **tree.SnapshotAt(event->revision), StreamView{"", Caller()}, &append));
  ASSERT_EQ(append.changes_size(), 1);
  EXPECT_FALSE(append.changes(0).full());
  ASSERT_EQ(append.changes(0).written_size(), 2);
  EXPECT_EQ(append.changes(0).written(0).stamp_ns(), 1'500 * kMs);
  EXPECT_EQ(append.changes(0).written(1).stamp_ns(), 2'000 * kMs);
  EXPECT_EQ(append.changes(0).frame().sample_count(), 4);
  // Without the newest pose: the copy holds it (written, here) in its history.
  EXPECT_FALSE(append.changes(0).frame().has_pose());
  EXPECT_TRUE(append.changes(0).frame().has_newest_stamp());
}

TEST(MirrorFeedTest, FramesBelowAnUnreadableFrameEnterAndLeaveASubtreeView) {
  // r/root -> r/x -> hidden (not readable) -> r/z; the caller may read r/ only.
  FrameTree tree;
  Commit(tree, {Static("world", ""), Static("r/root", "world"), Static("r/x", "r/root"),
                Static("hidden", "r/x"), Static("r/z", "hidden"), Static("r/out", "world")});
  auto principal = std::make_shared<Principal>();
  principal->name = "reader";
  principal->prefixes = {"r/"};
  const StreamView view{"r/root", Caller(principal, false)};

  // r/x leaves the subtree: r/z, a root of the copy's view below the hidden frame, goes too.
  PutFrame out_of = Static("r/x", "r/out");
  out_of.poses.clear();
  std::shared_ptr<const ChangeEvent> event = Commit(tree, {out_of});
  v1::WatchTreeEvent left;
  ASSERT_TRUE(MirrorEvent(*event, tree.SnapshotAt(event->revision - 1)->get(),
                          **tree.SnapshotAt(event->revision), view, &left));
  std::vector<std::string> gone;
  for (const v1::FrameChange& c : left.changes()) {
    EXPECT_EQ(c.kind(), v1::FrameChange::KIND_DELETED);
    EXPECT_TRUE(c.left_view());
    gone.push_back(c.frame().name());
  }
  EXPECT_EQ(gone, (std::vector<std::string>{"r/x", "r/z"}));

  // The hidden frame itself moves into the subtree: r/z comes with it, whole, a view root.
  PutFrame in = Static("hidden", "r/root");
  in.poses.clear();
  event = Commit(tree, {in});
  v1::WatchTreeEvent entered;
  ASSERT_TRUE(MirrorEvent(*event, tree.SnapshotAt(event->revision - 1)->get(),
                          **tree.SnapshotAt(event->revision), view, &entered));
  ASSERT_EQ(entered.changes_size(), 1);
  EXPECT_EQ(entered.changes(0).frame().name(), "r/z");
  EXPECT_TRUE(entered.changes(0).full());
  EXPECT_TRUE(entered.changes(0).view_root());
  for (const v1::FrameChange& c : entered.changes()) EXPECT_NE(c.frame().name(), "hidden");
}

}  // namespace
}  // namespace frametree::server
