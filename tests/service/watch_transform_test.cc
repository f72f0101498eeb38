// WatchTransform's rate and change filters over gRPC: min_interval (at most one event per
// interval, carrying the newest value) and the deadband on rotation angle (the other tests
// move translations only). Times are checked only as lower bounds the server guarantees, so a
// loaded machine makes them hold by more, never fail.
#include <chrono>
#include <cmath>
#include <string>
#include <vector>

#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "service_test_util.h"

namespace frametree::testing {
namespace {

using grpc::StatusCode;

constexpr double kTol = 1e-12;

class WatchTransformTest : public ServiceFixture {
 protected:
  // world ─ base (static).
  void SetUp() override {
    ServiceFixture::SetUp();
    v1::PutFramesRequest put;
    *put.add_operations() = Root("world");
    *put.add_operations() = Static("base", "world", Translation(0, 0, 0));
    ASSERT_EQ(Put(put), 1);
  }

  int64_t PutBase(const v1::TransformInput& pose) {
    v1::PutFramesRequest request;
    *request.add_operations() = Static("base", "world", pose);
    return Put(request);
  }

  // A watch of X_world_base; every read gives up after 30 s (a missing event fails, not hangs).
  std::unique_ptr<grpc::ClientReader<v1::WatchTransformEvent>> Watch(
      grpc::ClientContext* context, v1::WatchTransformRequest request) {
    context->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    request.mutable_lookup()->set_target_frame("world");
    request.mutable_lookup()->set_source_frame("base");
    return stub_->WatchTransform(context, request);
  }

  static void End(grpc::ClientContext* context,
                  grpc::ClientReader<v1::WatchTransformEvent>* reader) {
    context->TryCancel();
    v1::WatchTransformEvent ignored;
    while (reader->Read(&ignored)) {
    }
    reader->Finish();
  }
};

// A rotation of `angle` about z.
v1::TransformInput Yaw(double angle) {
  return Pose(std::cos(angle / 2), 0, 0, std::sin(angle / 2), 0, 0, 0);
}

TEST_F(WatchTransformTest, MinIntervalSendsAtMostOneEventPerIntervalWithTheNewestValue) {
  const absl::Duration interval = absl::Milliseconds(500);
  v1::WatchTransformRequest request;
  request.mutable_min_interval()->set_nanos(
      static_cast<int32_t>(absl::ToInt64Nanoseconds(interval)));
  grpc::ClientContext context;
  // The server sends its first event after the stream opened, and event k at least k
  // intervals after that one: event k arrives at least k intervals after `opened`.
  const absl::Time opened = absl::Now();
  auto reader = Watch(&context, request);
  v1::WatchTransformEvent event;
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.value().revision(), 1);
  // A burst of changes, then one more after the first coalesced event.
  int64_t last = 0;
  for (int i = 1; i <= 10; ++i) last = PutBase(Translation(i, 0, 0));
  const absl::Time burst_done = absl::Now();
  std::vector<int64_t> revisions;
  int k = 0;
  while (revisions.empty() || revisions.back() != last) {
    ASSERT_TRUE(reader->Read(&event)) << "no event with revision " << last;
    ++k;
    EXPECT_GE(absl::Now() - opened, k * interval) << "event " << k << " came too early";
    ASSERT_TRUE(event.has_value()) << event.error().message();
    revisions.push_back(event.value().revision());
  }
  // The newest value, never an older one after it; coalesced: fewer events than changes.
  EXPECT_NEAR(event.value().transform().translation().x(), 10, kTol);
  // Event k > 1 of the burst is sent only for a change after event k - 1, which was sent at
  // least k - 1 intervals after `opened`: a burst that committed within a few milliseconds
  // (the usual case) yields exactly one event.
  EXPECT_LE(static_cast<int64_t>(revisions.size()), 1 + (burst_done - opened) / interval);
  const int64_t after = PutBase(Translation(20, 0, 0));
  ASSERT_TRUE(reader->Read(&event));
  ++k;
  EXPECT_GE(absl::Now() - opened, k * interval);
  EXPECT_EQ(event.value().revision(), after);
  EXPECT_NEAR(event.value().transform().translation().x(), 20, kTol);
  End(&context, reader.get());
}

TEST_F(WatchTransformTest, MinIntervalMustBeAValidDuration) {
  v1::WatchTransformRequest request;
  request.mutable_min_interval()->set_seconds(-1);
  grpc::ClientContext context;
  auto reader = Watch(&context, request);
  v1::WatchTransformEvent event;
  EXPECT_FALSE(reader->Read(&event));
  EXPECT_GRPC_ERROR(reader->Finish(), StatusCode::INVALID_ARGUMENT, "min_interval");
}

TEST_F(WatchTransformTest, AngleDeadbandComparesWithTheLastValueSent) {
  v1::WatchTransformRequest request;
  request.set_deadband_angle_rad(0.1);
  request.set_deadband_distance_m(0.5);
  grpc::ClientContext context;
  auto reader = Watch(&context, request);
  v1::WatchTransformEvent event;
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.value().revision(), 1);
  // 0.06 rad from the value sent: inside. 0.12 rad: outside, though only 0.06 rad from the
  // previous (unsent) value.
  EXPECT_EQ(PutBase(Yaw(0.06)), 2);
  EXPECT_EQ(PutBase(Yaw(0.12)), 3);
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.value().revision(), 3);
  EXPECT_NEAR(event.value().transform().rotation().z(), std::sin(0.06), kTol);
  // A rotation well outside the angle band with no translation at all is sent too, and a
  // translation outside the distance band with no rotation change ends the test either way.
  EXPECT_EQ(PutBase(Yaw(0.15)), 4);  // 0.03 rad from the sent value: inside
  EXPECT_EQ(PutBase(Yaw(-0.2)), 5);  // 0.32 rad: outside
  // (Read before the next write: a stream still sending revision 5 when 6 arrives would send
  // the newer value instead, as it should.)
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.value().revision(), 5);
  const int64_t moved = PutBase(Pose(std::cos(-0.1), 0, 0, std::sin(-0.1), 1, 0, 0));
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.value().revision(), moved);
  End(&context, reader.get());
}

TEST_F(WatchTransformTest, DeadbandsMustBeFiniteAndNonNegative) {
  for (double bad : {-0.1, std::nan("")}) {
    for (bool angle : {true, false}) {
      v1::WatchTransformRequest request;
      if (angle) {
        request.set_deadband_angle_rad(bad);
      } else {
        request.set_deadband_distance_m(bad);
      }
      grpc::ClientContext context;
      auto reader = Watch(&context, request);
      v1::WatchTransformEvent event;
      EXPECT_FALSE(reader->Read(&event));
      EXPECT_GRPC_ERROR(reader->Finish(), StatusCode::INVALID_ARGUMENT,
                        angle ? "deadband_angle_rad" : "deadband_distance_m");
    }
  }
}

}  // namespace
}  // namespace frametree::testing
