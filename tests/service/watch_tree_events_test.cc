// WatchTree on the wire for what the other service tests do not reach: KIND_REPARENTED and
// KIND_RETYPED, time-to-live expiry by the server's own sweeper (KIND_EXPIRED, the expiry
// authority, the frames gone), a watch that falls behind the retained revisions
// (RESOURCE_EXHAUSTED, never a silent gap), and health NOT_SERVING once shutdown starts.
#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"
#include "service_test_util.h"

namespace frametree::testing {
namespace {

using grpc::StatusCode;

constexpr int64_t kSec = 1'000'000'000;

class WatchTreeEventsTest : public ServiceFixture {
 protected:
  using ServiceFixture::Put;
  int64_t Put(const v1::FrameOperation& op) {
    v1::PutFramesRequest request;
    *request.add_operations() = op;
    return Put(request);
  }

  grpc::Status GetFrame(const std::string& name, v1::Frame* frame = nullptr) {
    v1::GetFrameRequest request;
    request.set_name(name);
    v1::GetFrameResponse response;
    grpc::ClientContext context;
    grpc::Status status = stub_->GetFrame(&context, request, &response);
    if (frame != nullptr) *frame = response.frame();
    return status;
  }

  // A watch after `revision` whose reads give up after 30 s.
  std::unique_ptr<grpc::ClientReader<v1::WatchTreeEvent>> WatchAfter(grpc::ClientContext* context,
                                                                     int64_t revision) {
    context->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::WatchTreeRequest request;
    request.set_start_after_revision(revision);
    return stub_->WatchTree(context, request);
  }

  static const v1::FrameChange* ChangeOf(const v1::WatchTreeEvent& event, const std::string& name) {
    for (const v1::FrameChange& change : event.changes()) {
      if (change.frame().name() == name) return &change;
    }
    return nullptr;
  }

  static void End(grpc::ClientContext* context, grpc::ClientReader<v1::WatchTreeEvent>* reader) {
    context->TryCancel();
    v1::WatchTreeEvent ignored;
    while (reader->Read(&ignored)) {
    }
    reader->Finish();
  }
};

TEST_F(WatchTreeEventsTest, ReparentedAndRetypedFramesSayWhyTheirHistoryWasCleared) {
  const int64_t t = now_ns_.load();
  v1::PutFramesRequest setup;
  *setup.add_operations() = Root("world");
  *setup.add_operations() = Static("left", "world", Translation(1, 0, 0));
  *setup.add_operations() = Static("right", "world", Translation(-1, 0, 0));
  *setup.add_operations() = Dynamic("arm", "left", t, Translation(0, 1, 0));
  v1::FrameOperation second = Dynamic("arm", "left", t + kSec, Translation(0, 2, 0));
  const int64_t start = Put(setup);
  ASSERT_EQ(Put(second), start + 1);
  v1::Frame arm;
  ASSERT_TRUE(GetFrame("arm", &arm).ok());
  ASSERT_EQ(arm.sample_count(), 2);

  grpc::ClientContext context;
  auto reader = WatchAfter(&context, start + 1);
  // Re-parent arm under right with one new sample: the old history is gone.
  ASSERT_EQ(Put(Dynamic("arm", "right", t + 2 * kSec, Translation(0, 3, 0))), start + 2);
  // Retype left from static to dynamic.
  ASSERT_EQ(Put(Dynamic("left", "world", t, Translation(5, 0, 0))), start + 3);
  // A plain update, for contrast.
  ASSERT_EQ(Put(Dynamic("arm", "right", t + 3 * kSec, Translation(0, 4, 0))), start + 4);

  v1::WatchTreeEvent event;
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.revision(), start + 2);
  const v1::FrameChange* moved = ChangeOf(event, "arm");
  ASSERT_NE(moved, nullptr);
  EXPECT_EQ(moved->kind(), v1::FrameChange::KIND_REPARENTED);
  EXPECT_EQ(moved->frame().parent(), "right");
  EXPECT_EQ(moved->frame().sample_count(), 1);
  ASSERT_EQ(moved->samples_size(), 1);
  EXPECT_EQ(moved->samples(0).pose().rotation_translation().translation().y(), 3);

  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.revision(), start + 3);
  const v1::FrameChange* retyped = ChangeOf(event, "left");
  ASSERT_NE(retyped, nullptr);
  EXPECT_EQ(retyped->kind(), v1::FrameChange::KIND_RETYPED);
  EXPECT_EQ(retyped->frame().kind(), v1::FRAME_KIND_DYNAMIC);
  EXPECT_EQ(retyped->frame().sample_count(), 1);

  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.revision(), start + 4);
  ASSERT_NE(ChangeOf(event, "arm"), nullptr);
  EXPECT_EQ(ChangeOf(event, "arm")->kind(), v1::FrameChange::KIND_UPDATED);
  End(&context, reader.get());
}

// A watch that cannot keep up (its client reads nothing while more revisions commit than the
// server retains) ends with RESOURCE_EXHAUSTED after the revisions it could still send, in
// order and with no gap.
TEST_F(WatchTreeEventsTest, AWatchThatFallsBehindTheRetainedRevisionsIsResourceExhausted) {
  server::ServerOptions options;
  options.tree.retained_revisions = 4;
  StartServer(options);
  v1::PutFramesRequest setup;
  *setup.add_operations() = Root("world");
  const int64_t start = Put(setup);
  grpc::ClientContext context;
  auto reader = WatchAfter(&context, start);
  // The in-process channel hands a message over only when the client reads it, so the
  // stream holds at most one event while the client reads nothing. The first event is read
  // before the other writes, so that the stream is open before the revision it resumes after
  // leaves the retained window (else it would end at once with OUT_OF_RANGE).
  constexpr int kWrites = 40;
  std::vector<int64_t> received;
  v1::WatchTreeEvent event;
  ASSERT_EQ(Put(Static("a", "world", Translation(0, 0, 0))), start + 1);
  ASSERT_TRUE(reader->Read(&event));
  received.push_back(event.revision());
  for (int i = 1; i < kWrites; ++i) {
    ASSERT_EQ(Put(Static("a", "world", Translation(i, 0, 0))), start + 1 + i);
  }
  while (reader->Read(&event)) received.push_back(event.revision());
  const grpc::Status status = reader->Finish();
  EXPECT_GRPC_ERROR(status, StatusCode::RESOURCE_EXHAUSTED, "watch fell behind");
  EXPECT_LT(received.size(), static_cast<size_t>(kWrites));
  for (size_t i = 0; i < received.size(); ++i) {
    EXPECT_EQ(received[i], start + 1 + static_cast<int64_t>(i)) << "a gap in the revisions sent";
  }
  // The stream's end says what to do next, and the watcher can start over from a snapshot.
  EXPECT_NE(status.error_message().find("re-read with ListFrames"), std::string::npos);
  grpc::ClientContext again;
  auto fresh = WatchAfter(&again, 0);
  ASSERT_TRUE(fresh->Read(&event));
  EXPECT_TRUE(event.snapshot());
  EXPECT_EQ(event.revision(), start + kWrites);
  End(&again, fresh.get());
}

// The server's own sweeper (on, every 10 ms) deletes a frame whose time-to-live ran out, with
// its subtree, as one revision by the expiry authority; a frame that got a sample in time and
// a frame without a TTL stay.
class TtlSweeperTest : public WatchTreeEventsTest {
 protected:
  void SetUp() override {
    ttl_sweep_interval_ = absl::Milliseconds(10);
    WatchTreeEventsTest::SetUp();
  }
};

TEST_F(TtlSweeperTest, ExpiredFramesGoAsOneRevisionByTheExpiryAuthority) {
  const int64_t t = now_ns_.load();
  v1::PutFramesRequest setup;
  setup.set_authority("publisher");
  *setup.add_operations() = Root("world");
  for (const char* name : {"robot", "keeper"}) {
    v1::FrameOperation op = Dynamic(name, "world", t, Translation(1, 0, 0));
    op.mutable_upsert()->mutable_time_to_live()->set_seconds(1);
    *setup.add_operations() = op;
  }
  *setup.add_operations() = Static("robot/camera", "robot", Translation(0, 0, 1));
  *setup.add_operations() = Dynamic("forever", "world", t, Translation(2, 0, 0));
  const int64_t start = Put(setup);
  v1::Frame robot;
  ASSERT_TRUE(GetFrame("robot", &robot).ok());
  EXPECT_EQ(robot.time_to_live().seconds(), 1);

  grpc::ClientContext context;
  auto reader = WatchAfter(&context, start);
  now_ns_ += 6 * kSec / 10;  // 0.6 s: nothing is stale yet
  ASSERT_EQ(Put(Dynamic("keeper", "world", now_ns_.load(), Translation(3, 0, 0))), start + 1);
  now_ns_ += 6 * kSec / 10;  // 1.2 s: robot's last sample is older than its TTL, keeper's not

  v1::WatchTreeEvent event;
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.revision(), start + 1);
  ASSERT_TRUE(reader->Read(&event)) << "the sweeper committed no expiry";
  EXPECT_EQ(event.revision(), start + 2);
  EXPECT_EQ(event.authority(), "frametree/ttl");
  ASSERT_EQ(event.changes_size(), 2);
  for (const auto& [name, parent] :
       {std::pair{"robot", "world"}, std::pair{"robot/camera", "robot"}}) {
    const v1::FrameChange* change = ChangeOf(event, name);
    ASSERT_NE(change, nullptr) << name;
    EXPECT_EQ(change->kind(), v1::FrameChange::KIND_EXPIRED) << name;
    // An expired (or deleted) frame's change names its last parent.
    EXPECT_EQ(change->frame().parent(), parent) << name;
  }
  EXPECT_EQ(GetFrame("robot").error_code(), StatusCode::NOT_FOUND);
  EXPECT_EQ(GetFrame("robot/camera").error_code(), StatusCode::NOT_FOUND);
  EXPECT_GRPC_OK(GetFrame("keeper"));
  EXPECT_GRPC_OK(GetFrame("forever"));
  // Then keeper's turn: 1 s after its last sample it goes too, in a revision of its own.
  now_ns_ += kSec;
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.revision(), start + 3);
  ASSERT_EQ(event.changes_size(), 1);
  EXPECT_EQ(event.changes(0).frame().name(), "keeper");
  EXPECT_EQ(event.changes(0).kind(), v1::FrameChange::KIND_EXPIRED);
  EXPECT_GRPC_OK(GetFrame("forever"));
  End(&context, reader.get());
}

TEST(HealthShutdownTest, HealthIsNotServingOnceShutdownStarts) {
  server::ServerOptions options;
  options.listen_address = "127.0.0.1:0";
  options.service.ttl_sweep_interval = absl::ZeroDuration();
  auto server = server::Server::Start(options);
  ASSERT_TRUE(server.ok()) << server.status();
  auto channel = (*server)->grpc_server().InProcessChannel({});
  auto health = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  auto reader = health->Watch(&context, grpc::health::v1::HealthCheckRequest{});
  grpc::health::v1::HealthCheckResponse response;
  ASSERT_TRUE(reader->Read(&response));
  EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  std::thread stopper([&] { (*server)->Shutdown(absl::Seconds(5)); });
  const bool changed = reader->Read(&response);
  const auto status = response.status();
  context.TryCancel();
  while (reader->Read(&response)) {
  }
  reader->Finish();
  stopper.join();
  ASSERT_TRUE(changed) << "no health change when shutdown started";
  EXPECT_EQ(status, grpc::health::v1::HealthCheckResponse::NOT_SERVING);
}

}  // namespace
}  // namespace frametree::testing
