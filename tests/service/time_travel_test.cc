// Time travel over gRPC (LookupRequest.fixed_frame, source_time): X_T(t₁)S(t₂) = X_TF(t₁) ·
// X_FS(t₂), checked against 4x4 matrices with rotations that do not commute, its request
// errors, and the prefix check on the fixed frame.
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>

#include "absl/strings/str_cat.h"
#include "server/auth.h"
#include "service_test_util.h"
#include "wire_math.h"

namespace frametree::testing {
namespace {

using grpc::StatusCode;

constexpr int64_t kSec = 1'000'000'000;
constexpr double kTol = 1e-9;

// A rotation of `angle` about the axis (ax, ay, az), normalised here, as {w, x, y, z}.
std::array<double, 4> AxisAngle(double ax, double ay, double az, double angle) {
  const double n = std::sqrt(ax * ax + ay * ay + az * az);
  const double s = std::sin(angle / 2) / n;
  return {std::cos(angle / 2), ax * s, ay * s, az * s};
}

struct Pose3 {
  std::array<double, 4> r;
  std::array<double, 3> t;
  v1::TransformInput Wire() const { return Pose(r[0], r[1], r[2], r[3], t[0], t[1], t[2]); }
  Mat4 Matrix() const { return Homogeneous(r[0], r[1], r[2], r[3], t[0], t[1], t[2]); }
};

class TimeTravelTest : public ServiceFixture {
 protected:
  // odom ─ base (dynamic: two samples, each rotating about a different axis) ─ camera (static).
  void SetUp() override {
    ServiceFixture::SetUp();
    t0_ = now_ns_.load();
    v1::PutFramesRequest put;
    *put.add_operations() = Root("odom");
    *put.add_operations() = Dynamic("base", "odom", t1(), base_t1_.Wire());
    v1::Sample* second = put.mutable_operations(1)->mutable_upsert()->add_samples();
    *second->mutable_stamp() = Stamp(t2());
    *second->mutable_pose() = base_t2_.Wire();
    *put.add_operations() = Static("camera", "base", camera_.Wire());
    v1::PutFramesResponse response;
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->PutFrames(&context, put, &response).ok());
  }

  int64_t t1() const { return t0_ + 1 * kSec; }
  int64_t t2() const { return t0_ + 2 * kSec; }

  v1::LookupRequest Travel(const std::string& target, int64_t target_time,
                           const std::string& source, int64_t source_time,
                           const std::string& fixed) const {
    v1::LookupRequest request;
    request.set_target_frame(target);
    request.set_source_frame(source);
    request.set_mode(v1::TIME_MODE_AT);
    *request.mutable_time() = Stamp(target_time);
    *request.mutable_source_time() = Stamp(source_time);
    request.set_fixed_frame(fixed);
    return request;
  }

  grpc::Status Lookup(const v1::LookupRequest& request, v1::LookupResponse* response) {
    grpc::ClientContext context;
    return stub_->Lookup(&context, request, response);
  }

  int64_t t0_ = 0;
  const Pose3 base_t1_{AxisAngle(0, 0, 1, 1.1), {1, 0, 0}};
  const Pose3 base_t2_{AxisAngle(1, 0, 0, -0.8), {0.5, 2, -1}};
  const Pose3 camera_{AxisAngle(1, 2, 3, 0.6), {0, 0.2, 0.5}};
};

TEST_F(TimeTravelTest, TargetLegAtItsTimeTimesSourceLegAtItsTime) {
  // Target base at t1, source camera at t2, through odom:
  //   X_B(t1)C(t2) = X_OB(t1)⁻¹ · X_OB(t2) · X_BC.
  const Mat4 X_TF = RigidInverse(base_t1_.Matrix());
  const Mat4 X_FS = base_t2_.Matrix() * camera_.Matrix();
  const Mat4 expected = X_TF * X_FS;
  // The case tells the order apart: the legs swapped, or the times swapped, differ by far.
  ASSERT_GT(MaxAbsDifference(expected, X_FS * X_TF), 0.1);
  ASSERT_GT(MaxAbsDifference(
                expected, RigidInverse(base_t2_.Matrix()) * base_t1_.Matrix() * camera_.Matrix()),
            0.1);

  v1::LookupResponse response;
  ASSERT_TRUE(Lookup(Travel("base", t1(), "camera", t2(), "odom"), &response).ok());
  EXPECT_LT(MaxAbsDifference(FromWire(response.transform()), expected), kTol);
  EXPECT_EQ(response.time_used().seconds(), Stamp(t1()).seconds());

  // The same through LookupBatch, beside the reverse trip (camera at t2 seen from base at t1
  // inverted): X_C(t2)B(t1) = (X_B(t1)C(t2))⁻¹.
  v1::LookupBatchRequest batch;
  *batch.add_lookups() = Travel("base", t1(), "camera", t2(), "odom");
  *batch.add_lookups() = Travel("camera", t2(), "base", t1(), "odom");
  v1::LookupBatchResponse answers;
  grpc::ClientContext context;
  ASSERT_TRUE(stub_->LookupBatch(&context, batch, &answers).ok());
  ASSERT_EQ(answers.results_size(), 2);
  ASSERT_TRUE(answers.results(0).has_response()) << answers.results(0).error().message();
  ASSERT_TRUE(answers.results(1).has_response()) << answers.results(1).error().message();
  EXPECT_LT(MaxAbsDifference(FromWire(answers.results(0).response().transform()), expected), kTol);
  EXPECT_LT(
      MaxAbsDifference(FromWire(answers.results(1).response().transform()), RigidInverse(expected)),
      kTol);
}

TEST_F(TimeTravelTest, BothLegsAtOneTimeIsTheOrdinaryLookup) {
  // With t1 = t2 the fixed frame cancels out: X_B(t2)C(t2) = X_BC, whatever odom does.
  v1::LookupResponse response;
  ASSERT_TRUE(Lookup(Travel("base", t2(), "camera", t2(), "odom"), &response).ok());
  EXPECT_LT(MaxAbsDifference(FromWire(response.transform()), camera_.Matrix()), kTol);
}

TEST_F(TimeTravelTest, RequestErrors) {
  v1::LookupResponse response;
  // fixed_frame needs TIME_MODE_AT with both times.
  v1::LookupRequest latest = Travel("base", t1(), "camera", t2(), "odom");
  latest.set_mode(v1::TIME_MODE_LATEST);
  latest.clear_time();
  EXPECT_GRPC_ERROR(Lookup(latest, &response), StatusCode::INVALID_ARGUMENT,
                    "fixed_frame: time travel needs mode TIME_MODE_AT");
  v1::LookupRequest common = latest;
  common.set_mode(v1::TIME_MODE_LATEST_COMMON);
  EXPECT_GRPC_ERROR(Lookup(common, &response), StatusCode::INVALID_ARGUMENT, "TIME_MODE_AT");
  v1::LookupRequest no_source_time = Travel("base", t1(), "camera", t2(), "odom");
  no_source_time.clear_source_time();
  EXPECT_GRPC_ERROR(Lookup(no_source_time, &response), StatusCode::INVALID_ARGUMENT,
                    "fixed_frame: time travel needs mode TIME_MODE_AT with `time`");
  v1::LookupRequest no_fixed = Travel("base", t1(), "camera", t2(), "odom");
  no_fixed.clear_fixed_frame();
  EXPECT_GRPC_ERROR(Lookup(no_fixed, &response), StatusCode::INVALID_ARGUMENT,
                    "source_time: set without fixed_frame");
  EXPECT_GRPC_ERROR(Lookup(Travel("base", t1(), "camera", t2(), "bad//name"), &response),
                    StatusCode::INVALID_ARGUMENT, "fixed_frame");
  EXPECT_GRPC_ERROR(Lookup(Travel("base", t1(), "camera", t2(), "nowhere"), &response),
                    StatusCode::NOT_FOUND, "nowhere");
  // Each leg is range-checked at its own time: the source leg at t2 + 1 s is after base's
  // newest sample, the target leg at t1 - 1 s before its oldest.
  EXPECT_GRPC_ERROR(Lookup(Travel("base", t1(), "camera", t2() + kSec, "odom"), &response),
                    StatusCode::OUT_OF_RANGE, "base");
  EXPECT_GRPC_ERROR(Lookup(Travel("base", t1() - kSec, "camera", t2(), "odom"), &response),
                    StatusCode::OUT_OF_RANGE, "base");
  // In a batch the field is named with its index, and the other lookups still answer.
  v1::LookupBatchRequest batch;
  *batch.add_lookups() = Travel("base", t1(), "camera", t2(), "odom");
  *batch.add_lookups() = latest;
  v1::LookupBatchResponse answers;
  grpc::ClientContext context;
  ASSERT_TRUE(stub_->LookupBatch(&context, batch, &answers).ok());
  ASSERT_EQ(answers.results_size(), 2);
  EXPECT_TRUE(answers.results(0).has_response());
  EXPECT_EQ(answers.results(1).error().code(), static_cast<int>(StatusCode::INVALID_ARGUMENT));
  EXPECT_NE(answers.results(1).error().message().find("lookups[1].fixed_frame"), std::string::npos)
      << answers.results(1).error().message();
  // A watch follows the newest revision: time travel cannot be watched.
  grpc::ClientContext watch_context;
  v1::WatchTransformRequest watch;
  *watch.mutable_lookup() = Travel("base", t1(), "camera", t2(), "odom");
  auto reader = stub_->WatchTransform(&watch_context, watch);
  v1::WatchTransformEvent event;
  EXPECT_FALSE(reader->Read(&event));
  EXPECT_GRPC_ERROR(reader->Finish(), StatusCode::INVALID_ARGUMENT,
                    "time travel cannot be watched");
}

// A credential limited to robot1/ may not read through a fixed frame outside its prefix.
class TimeTravelPrefixTest : public ServiceFixture {
 protected:
  void SetUp() override {
    auth_file_ = absl::StrCat(::testing::TempDir(), "/frametree-travel-auth-", getpid(), ".txt");
    {
      std::ofstream out(auth_file_, std::ios::trunc);
      out << "sha256:" << server::Sha256Hex("tok-admin") << " admin admin\n"
          << "sha256:" << server::Sha256Hex("tok-r1") << " robot1_reader read robot1/\n";
    }
    server::ServerOptions options;
    options.auth.file = auth_file_;
    StartServer(options);
    const int64_t t = now_ns_.load();
    v1::PutFramesRequest put;
    *put.add_operations() = Root("world");
    *put.add_operations() = Static("robot1/odom", "world", Translation(1, 0, 0));
    *put.add_operations() = Dynamic("robot1/base", "robot1/odom", t, Translation(0, 1, 0));
    v1::PutFramesResponse response;
    grpc::ClientContext context;
    context.AddMetadata("authorization", "Bearer tok-admin");
    ASSERT_TRUE(stub_->PutFrames(&context, put, &response).ok());
  }
  void TearDown() override {
    server_.reset();
    std::remove(auth_file_.c_str());
  }

  grpc::Status TravelAs(const std::string& token, const std::string& fixed) {
    v1::LookupRequest request;
    request.set_target_frame("robot1/base");
    request.set_source_frame("robot1/base");
    request.set_mode(v1::TIME_MODE_AT);
    *request.mutable_time() = Stamp(now_ns_.load());
    *request.mutable_source_time() = Stamp(now_ns_.load());
    request.set_fixed_frame(fixed);
    grpc::ClientContext context;
    context.AddMetadata("authorization", "Bearer " + token);
    v1::LookupResponse response;
    return stub_->Lookup(&context, request, &response);
  }

  std::string auth_file_;
};

TEST_F(TimeTravelPrefixTest, FixedFrameOutsideThePrefixIsPermissionDenied) {
  EXPECT_GRPC_OK(TravelAs("tok-r1", "robot1/odom"));
  EXPECT_GRPC_ERROR(TravelAs("tok-r1", "world"), StatusCode::PERMISSION_DENIED, "fixed_frame");
  EXPECT_GRPC_ERROR(TravelAs("tok-r1", "world"), StatusCode::PERMISSION_DENIED, "'world'");
  EXPECT_GRPC_OK(TravelAs("tok-admin", "world"));
}

}  // namespace
}  // namespace frametree::testing
