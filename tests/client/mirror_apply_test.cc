// How a Mirror applies the server's revisions: one-sample revisions in place (through a cached
// prepared sample, which every structural change must invalidate), small revisions on gRPC's
// callback threads, big and structural ones handed to the mirror's own thread. Whatever path
// a revision takes, the copy equals the server's tree after it.
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "client/mirror.h"
#include "gtest/gtest.h"
#include "tests/client/mirror_test_util.h"

namespace frametree {
namespace {

using testing::ConnectTo;
using testing::ExpectSameTree;
using testing::StartMirrorServer;
using testing::Yaw;

constexpr TimeNs kMs = 1'000'000;

class MirrorApplyTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server::ServerOptions options;
    options.service.ttl_sweep_interval = absl::ZeroDuration();
    server_ = StartMirrorServer(options);
    ASSERT_NE(server_, nullptr);
    client_ = ConnectTo(server_->port());
    ClientOptions other;
    other.authority = "another-writer";
    other_ = ConnectTo(server_->port(), other);
    ASSERT_TRUE(client_->PutStatic("world", "", RigidTransform::Identity()).ok());
    ASSERT_TRUE(client_->PutStatic("table", "world", Yaw(0.3, 1, 0, 0)).ok());
    for (int k = 0; k < 4; ++k) Sample(*client_, "arm", "world");
    mirror_ = Mirror::Start(*client_);
    ASSERT_TRUE(mirror_->WaitUntilSynced(absl::Now() + absl::Seconds(10)).ok());
  }

  // One sample of `frame` under `parent` written by `writer`, at the next stamp.
  void Sample(Client& writer, const std::string& frame, const std::string& parent) {
    ++stamp_;
    ASSERT_TRUE(
        writer.PutSample(frame, parent, Yaw(0.01 * stamp_, stamp_, 0, 0), stamp_ * kMs).ok());
  }

  // The mirror caught up with the server's newest revision and holds its tree.
  void ExpectFollowed(const std::string& step) {
    SCOPED_TRACE(step);
    const int64_t r = server_->service().tree().revision();
    ASSERT_TRUE(mirror_->WaitForRevision(r, absl::Now() + absl::Seconds(10)).ok());
    ExpectSameTree(*server_->service().tree().snapshot(), **mirror_->snapshot(), r);
    EXPECT_EQ(mirror_->status().resyncs, 0);
    EXPECT_TRUE(mirror_->status().last_error.ok()) << mirror_->status().last_error;
  }

  int64_t InPlace() const { return mirror_->status().replayed_in_place; }

  std::unique_ptr<server::Server> server_;
  std::unique_ptr<Client> client_, other_;
  std::unique_ptr<Mirror> mirror_;
  int64_t stamp_ = 1000;
};

// Each structural change is followed by samples, which must land on the frame as it now is:
// the prepared sample cached for the frame before the change must not be used after it.
TEST_F(MirrorApplyTest, SamplesAfterEveryStructuralChangeLandWhereTheFrameNowIs) {
  const int64_t in_place_before = InPlace();
  for (int k = 0; k < 5; ++k) Sample(*client_, "arm", "world");
  ExpectFollowed("samples");
  EXPECT_GE(InPlace(), in_place_before + 4) << "one-sample revisions replayed in place";

  Sample(*client_, "arm", "table");  // a re-parent: the history starts again under `table`
  for (int k = 0; k < 3; ++k) Sample(*client_, "arm", "table");
  ExpectFollowed("re-parented");

  for (int k = 0; k < 3; ++k) Sample(*other_, "arm", "table");  // another authority
  ExpectFollowed("another authority");

  WriteBatch ttl;
  ttl.ops.push_back(PutFrame{"arm", "table", FrameKind::kDynamic, {}, TimeNs{3'600'000 * kMs}, {}});
  ASSERT_TRUE(client_->PutFrames(ttl).ok());
  for (int k = 0; k < 3; ++k) Sample(*client_, "arm", "table");
  ExpectFollowed("a TTL set");

  WriteBatch limits;
  limits.ops.push_back(PutFrame{
      "arm", "table", FrameKind::kDynamic, {}, {}, HistoryLimits{kDefaultHistoryWindowNs, 4}});
  ASSERT_TRUE(client_->PutFrames(limits).ok());
  for (int k = 0; k < 6; ++k) Sample(*client_, "arm", "table");
  ExpectFollowed("history limits set");
  EXPECT_EQ(mirror_->GetFrame("arm")->frame.sample_count, 4);

  ASSERT_TRUE(client_->DeleteFrames({"arm"}).ok());
  for (int k = 0; k < 3; ++k) Sample(*client_, "arm", "world");  // created again, elsewhere
  ExpectFollowed("deleted and created again");

  WriteBatch retype;
  retype.ops.push_back(
      PutFrame{"arm", "world", FrameKind::kStatic, {PoseInput{{}, Yaw(1, 0, 0, 0)}}, {}, {}});
  ASSERT_TRUE(client_->PutFrames(retype).ok());
  ASSERT_TRUE(client_->DeleteFrames({"arm"}).ok());
  for (int k = 0; k < 3; ++k) Sample(*client_, "arm", "world");
  ExpectFollowed("retyped, deleted, dynamic again");
  EXPECT_GT(InPlace(), in_place_before + 10);
}

// Revisions too big or too structural for a gRPC thread (many frames, a re-parent of a frame
// with a subtree, a recursive delete) go to the mirror's own thread, which then asks for the
// next event: the stream goes on, in order, with the small revisions between them.
TEST_F(MirrorApplyTest, BigAndStructuralRevisionsAreAppliedInOrderWithTheSmallOnes) {
  for (int round = 0; round < 3; ++round) {
    WriteBatch many;
    const std::string top = absl::StrCat("rack", round);
    many.ops.push_back(
        PutFrame{top, "world", FrameKind::kStatic, {PoseInput{{}, Yaw(0, round, 0, 0)}}, {}, {}});
    for (int i = 0; i < 40; ++i) {
      many.ops.push_back(PutFrame{absl::StrCat(top, "/slot", i),
                                  top,
                                  FrameKind::kStatic,
                                  {PoseInput{{}, Yaw(0.1 * i, 0, i, 0)}},
                                  {},
                                  {}});
    }
    ASSERT_TRUE(client_->PutFrames(many).ok());
    Sample(*client_, "arm", "world");
    ASSERT_TRUE(client_->PutStatic(top, "table", Yaw(0.2, 0, 0, round)).ok());  // with 40 below
    Sample(*client_, "arm", "world");
    ExpectFollowed(absl::StrCat("round ", round, ": created and moved"));
    EXPECT_EQ(mirror_->GetFrame(absl::StrCat(top, "/slot39"))->frame.depth, 3);
  }
  ASSERT_TRUE(client_->DeleteFrames({"rack1"}, /*recursive=*/true).ok());
  Sample(*client_, "arm", "world");
  ExpectFollowed("a subtree deleted");
  EXPECT_FALSE(mirror_->GetFrame("rack1/slot0").ok());
}

}  // namespace
}  // namespace frametree
