// WatchTree's snapshot in bounded events over a TCP channel with gRPC's default limits: at most
// 1,000 frames and 2 MiB an event, all of one revision, parents before children across events,
// snapshot_complete on the last alone; then the changes after that revision.
#include <grpcpp/grpcpp.h>

#include <map>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "service_test_util.h"
#include "wire/metadata.h"

namespace frametree::testing {
namespace {

using grpc::StatusCode;

class WatchSnapshotTest : public TcpServiceFixture {
 protected:
  // Reads the snapshot's events (until snapshot_complete), checking what every one of them
  // must hold; returns them.
  static std::vector<v1::WatchTreeEvent> ReadSnapshot(
      grpc::ClientReader<v1::WatchTreeEvent>& reader) {
    std::vector<v1::WatchTreeEvent> events;
    v1::WatchTreeEvent event;
    while (reader.Read(&event)) {
      EXPECT_TRUE(event.snapshot());
      EXPECT_LE(event.changes_size(), 1'000);
      EXPECT_LE(event.ByteSizeLong(), size_t{2} << 20);
      if (!events.empty()) {
        EXPECT_EQ(event.revision(), events[0].revision());
      }
      for (const v1::FrameChange& change : event.changes()) {
        EXPECT_EQ(change.kind(), v1::FrameChange::KIND_CREATED);
      }
      events.push_back(event);
      if (event.snapshot_complete()) break;
    }
    return events;
  }

  // The frames of the snapshot events, checking that each parent came first.
  static std::map<std::string, v1::Frame> Frames(const std::vector<v1::WatchTreeEvent>& events) {
    std::map<std::string, v1::Frame> seen;
    for (const v1::WatchTreeEvent& event : events) {
      for (const v1::FrameChange& change : event.changes()) {
        const v1::Frame& frame = change.frame();
        EXPECT_TRUE(frame.parent().empty() || seen.contains(frame.parent()))
            << frame.name() << " before its parent " << frame.parent();
        EXPECT_TRUE(seen.emplace(frame.name(), frame).second) << frame.name() << " twice";
      }
    }
    return seen;
  }

  static void Cancel(grpc::ClientContext& context, grpc::ClientReader<v1::WatchTreeEvent>& reader) {
    context.TryCancel();
    v1::WatchTreeEvent ignored;
    while (reader.Read(&ignored)) {
    }
    EXPECT_EQ(reader.Finish().error_code(), StatusCode::CANCELLED);
  }
};

TEST_F(WatchSnapshotTest, SnapshotComesInBoundedEventsThenTheChanges) {
  const int64_t revision = PutTree(25, 99);  // 2,501 frames
  grpc::ClientContext context;
  auto reader = tcp_->WatchTree(&context, {});
  const std::vector<v1::WatchTreeEvent> events = ReadSnapshot(*reader);
  ASSERT_EQ(events.size(), 3u);
  EXPECT_EQ(events[0].revision(), revision);
  EXPECT_EQ(events[0].changes_size(), 1'000);
  EXPECT_EQ(events[1].changes_size(), 1'000);
  EXPECT_EQ(events[2].changes_size(), 501);
  EXPECT_FALSE(events[0].snapshot_complete());
  EXPECT_FALSE(events[1].snapshot_complete());
  EXPECT_TRUE(events[2].snapshot_complete());
  EXPECT_EQ(Frames(events).size(), 2'501u);
  // The stream says so up front, for clients that also talk to servers sending one event.
  const auto parts = context.GetServerInitialMetadata().find(wire::kSnapshotPartsMetadata);
  ASSERT_NE(parts, context.GetServerInitialMetadata().end());
  EXPECT_EQ(std::string(parts->second.data(), parts->second.size()), "1");

  ASSERT_EQ(Put(Static("g3/l3", "g3", Translation(0, 0, 7))), revision + 1);
  v1::WatchTreeEvent change;
  ASSERT_TRUE(reader->Read(&change));
  EXPECT_EQ(change.revision(), revision + 1);
  EXPECT_FALSE(change.snapshot());
  EXPECT_FALSE(change.snapshot_complete());
  ASSERT_EQ(change.changes_size(), 1);
  EXPECT_EQ(change.changes(0).kind(), v1::FrameChange::KIND_UPDATED);
  Cancel(context, *reader);
}

// A write while the snapshot is being read: its events still hold the snapshot's revision (the
// frame written shows its old pose), and the write follows as a change.
TEST_F(WatchSnapshotTest, AWriteDuringTheSnapshotFollowsIt) {
  const int64_t revision = PutTree(25, 99);
  grpc::ClientContext context;
  auto reader = tcp_->WatchTree(&context, {});
  v1::WatchTreeEvent first;
  ASSERT_TRUE(reader->Read(&first));
  ASSERT_TRUE(first.snapshot());
  ASSERT_FALSE(first.snapshot_complete());
  // g9's leaves come last in parents-first order (by depth, then name).
  ASSERT_EQ(Put(Static("g9/l98", "g9", Translation(0, 0, 42))), revision + 1);
  std::vector<v1::WatchTreeEvent> events = ReadSnapshot(*reader);
  events.insert(events.begin(), first);
  ASSERT_EQ(events.size(), 3u);
  ASSERT_TRUE(events.back().snapshot_complete());
  const std::map<std::string, v1::Frame> frames = Frames(events);
  EXPECT_EQ(frames.size(), 2'501u);
  EXPECT_EQ(frames.at("g9/l98").pose().translation().z(), 0);
  v1::WatchTreeEvent change;
  ASSERT_TRUE(reader->Read(&change));
  EXPECT_EQ(change.revision(), revision + 1);
  EXPECT_FALSE(change.snapshot());
  ASSERT_EQ(change.changes_size(), 1);
  EXPECT_EQ(change.changes(0).frame().pose().translation().z(), 42);
  Cancel(context, *reader);
}

// A subtree's snapshot and an empty tree's: one event each, complete.
TEST_F(WatchSnapshotTest, SmallSnapshotsAreOneCompleteEvent) {
  {
    grpc::ClientContext context;
    auto reader = tcp_->WatchTree(&context, {});
    const std::vector<v1::WatchTreeEvent> events = ReadSnapshot(*reader);
    ASSERT_EQ(events.size(), 1u);
    EXPECT_EQ(events[0].changes_size(), 0);
    EXPECT_TRUE(events[0].snapshot_complete());
    Cancel(context, *reader);
  }
  PutTree(25, 99);
  grpc::ClientContext context;
  v1::WatchTreeRequest request;
  request.set_root("g7");
  auto reader = tcp_->WatchTree(&context, request);
  const std::vector<v1::WatchTreeEvent> events = ReadSnapshot(*reader);
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].changes_size(), 100);
  EXPECT_TRUE(events[0].snapshot_complete());
  EXPECT_EQ(events[0].changes(0).frame().name(), "g7");
  Cancel(context, *reader);
}

}  // namespace
}  // namespace frametree::testing
