// Transforms on the wire: a TransformInput.dual_quaternion means the pose Q = r + ε ½ t r
// (rotate by r, then translate by t), and every Transform the server returns carries that
// dual part (not only one with r·d = 0), checked against a product computed here.
#include <array>
#include <cmath>

#include "service_test_util.h"
#include "wire_math.h"

namespace frametree::testing {
namespace {

constexpr double kTol = 1e-12;

class WireTransformTest : public ServiceFixture {
 protected:
  // r: 2 rad about (1, -2, 0.5); t = (0.3, -1.2, 2.5). d = ½ t r, t as a pure quaternion.
  void SetUp() override {
    ServiceFixture::SetUp();
    const double n = std::sqrt(1 + 4 + 0.25);
    const double s = std::sin(1.0) / n;
    r_ = {std::cos(1.0), 1 * s, -2 * s, 0.5 * s};
    const std::array<double, 4> tr = QuatProduct({0, t_[0], t_[1], t_[2]}, r_);
    for (int i = 0; i < 4; ++i) d_[i] = 0.5 * tr[i];
  }

  static v1::TransformInput DualQuaternionInput(const std::array<double, 4>& r,
                                                const std::array<double, 4>& d) {
    v1::TransformInput in;
    auto* dq = in.mutable_dual_quaternion();
    dq->mutable_real()->set_w(r[0]);
    dq->mutable_real()->set_x(r[1]);
    dq->mutable_real()->set_y(r[2]);
    dq->mutable_real()->set_z(r[3]);
    dq->mutable_dual()->set_w(d[0]);
    dq->mutable_dual()->set_x(d[1]);
    dq->mutable_dual()->set_y(d[2]);
    dq->mutable_dual()->set_z(d[3]);
    return in;
  }

  // The transform a lookup of world <- `name` returns.
  v1::Transform LookupWorld(const std::string& name) {
    v1::LookupRequest request;
    request.set_target_frame("world");
    request.set_source_frame(name);
    v1::LookupResponse response;
    grpc::ClientContext context;
    const grpc::Status status = stub_->Lookup(&context, request, &response);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return response.transform();
  }

  // The output's own three parts agree with the convention: dual = ½ t r, real = rotation.
  static void ExpectConventional(const v1::Transform& X) {
    const v1::Quaternion& q = X.rotation();
    const v1::Vector3& t = X.translation();
    const std::array<double, 4> tr =
        QuatProduct({0, t.x(), t.y(), t.z()}, {q.w(), q.x(), q.y(), q.z()});
    const v1::Quaternion& d = X.dual_quaternion().dual();
    EXPECT_NEAR(d.w(), 0.5 * tr[0], kTol);
    EXPECT_NEAR(d.x(), 0.5 * tr[1], kTol);
    EXPECT_NEAR(d.y(), 0.5 * tr[2], kTol);
    EXPECT_NEAR(d.z(), 0.5 * tr[3], kTol);
    const v1::Quaternion& real = X.dual_quaternion().real();
    EXPECT_EQ(real.w(), q.w());
    EXPECT_EQ(real.x(), q.x());
    EXPECT_EQ(real.y(), q.y());
    EXPECT_EQ(real.z(), q.z());
    EXPECT_GE(real.w(), 0);  // canonical sign
  }

  void ExpectPose(const v1::Transform& X) {
    EXPECT_NEAR(X.rotation().w(), r_[0], kTol);
    EXPECT_NEAR(X.rotation().x(), r_[1], kTol);
    EXPECT_NEAR(X.rotation().y(), r_[2], kTol);
    EXPECT_NEAR(X.rotation().z(), r_[3], kTol);
    EXPECT_NEAR(X.translation().x(), t_[0], kTol);
    EXPECT_NEAR(X.translation().y(), t_[1], kTol);
    EXPECT_NEAR(X.translation().z(), t_[2], kTol);
    EXPECT_NEAR(X.dual_quaternion().dual().w(), d_[0], kTol);
    EXPECT_NEAR(X.dual_quaternion().dual().x(), d_[1], kTol);
    EXPECT_NEAR(X.dual_quaternion().dual().y(), d_[2], kTol);
    EXPECT_NEAR(X.dual_quaternion().dual().z(), d_[3], kTol);
  }

  std::array<double, 4> r_{};
  const std::array<double, 3> t_{0.3, -1.2, 2.5};
  std::array<double, 4> d_{};
};

TEST_F(WireTransformTest, DualQuaternionInputMeansRotateThenTranslate) {
  std::array<double, 4> minus_r{}, minus_d{};
  for (int i = 0; i < 4; ++i) {
    minus_r[i] = -r_[i];
    minus_d[i] = -d_[i];
  }
  v1::PutFramesRequest put;
  *put.add_operations() = Root("world");
  *put.add_operations() = Static("dq", "world", DualQuaternionInput(r_, d_));
  *put.add_operations() = Static("minus_dq", "world", DualQuaternionInput(minus_r, minus_d));
  *put.add_operations() =
      Static("rt", "world", Pose(r_[0], r_[1], r_[2], r_[3], t_[0], t_[1], t_[2]));
  v1::PutFramesResponse response;
  grpc::ClientContext context;
  ASSERT_TRUE(stub_->PutFrames(&context, put, &response).ok());
  for (const char* name : {"dq", "minus_dq", "rt"}) {
    SCOPED_TRACE(name);
    const v1::Transform X = LookupWorld(name);
    ExpectPose(X);
    ExpectConventional(X);
  }
  // A point through the stored pose: p_world = R p + t, with R from the matrix formula.
  v1::ApplyRequest apply;
  apply.mutable_transform()->mutable_lookup()->set_target_frame("world");
  apply.mutable_transform()->mutable_lookup()->set_source_frame("dq");
  for (double v : {0.7, -0.4, 1.9}) apply.add_points(v);
  v1::ApplyResponse applied;
  grpc::ClientContext apply_context;
  ASSERT_TRUE(stub_->Apply(&apply_context, apply, &applied).ok());
  const Mat4 M = Homogeneous(r_[0], r_[1], r_[2], r_[3], t_[0], t_[1], t_[2]);
  ASSERT_EQ(applied.points_size(), 3);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(applied.points(i), M[i][0] * 0.7 + M[i][1] * -0.4 + M[i][2] * 1.9 + M[i][3], kTol);
  }
}

TEST_F(WireTransformTest, ComposedOutputsCarryTheConventionalDualPart) {
  // world ─ a (the pose above) ─ b (another rotation and translation): X_wb = X_wa · X_ab.
  v1::PutFramesRequest put;
  *put.add_operations() = Root("world");
  *put.add_operations() = Static("a", "world", DualQuaternionInput(r_, d_));
  *put.add_operations() = Static("b", "a", Pose(std::cos(0.4), 0, std::sin(0.4), 0, 1, 2, 3));
  v1::PutFramesResponse response;
  grpc::ClientContext context;
  ASSERT_TRUE(stub_->PutFrames(&context, put, &response).ok());
  const v1::Transform X = LookupWorld("b");
  ExpectConventional(X);
  const Mat4 expected = Homogeneous(r_[0], r_[1], r_[2], r_[3], t_[0], t_[1], t_[2]) *
                        Homogeneous(std::cos(0.4), 0, std::sin(0.4), 0, 1, 2, 3);
  EXPECT_LT(MaxAbsDifference(FromWire(X), expected), 1e-12);
}

}  // namespace
}  // namespace frametree::testing
