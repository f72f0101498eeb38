// The fixture of the FrameTreeService tests (frametree_service_test.cc and
// frametree_service_watch_test.cc): a small tree and one-line calls over the real channel.
#ifndef FRAMETREE_TESTS_SERVICE_FRAMETREE_SERVICE_FIXTURE_H_
#define FRAMETREE_TESTS_SERVICE_FRAMETREE_SERVICE_FIXTURE_H_

#include <cmath>
#include <string>

#include "service_test_util.h"

namespace frametree::testing {

using grpc::StatusCode;

// Round-off of a few compositions of unit quaternions: far below any real error.
constexpr double kTol = 1e-12;

class FrameTreeServiceTest : public ServiceFixture {
 protected:
  // world <- base (translation 1,2,3) <- arm (90° about z, then 1,0,0), and a second tree.
  int64_t PutSmallTree() {
    v1::PutFramesRequest request;
    *request.add_operations() = Root("world");
    *request.add_operations() = Static("base", "world", Translation(1, 2, 3));
    *request.add_operations() =
        Static("arm", "base", Pose(std::sqrt(0.5), 0, 0, std::sqrt(0.5), 1, 0, 0));
    *request.add_operations() = Root("moon");
    request.set_authority("test");
    v1::PutFramesResponse response;
    grpc::ClientContext context;
    EXPECT_GRPC_OK(stub_->PutFrames(&context, request, &response));
    return response.revision();
  }

  grpc::Status Put(const v1::PutFramesRequest& request, v1::PutFramesResponse* response = nullptr) {
    v1::PutFramesResponse ignored;
    grpc::ClientContext context;
    return stub_->PutFrames(&context, request, response != nullptr ? response : &ignored);
  }
  grpc::Status Put(const v1::FrameOperation& op) {
    v1::PutFramesRequest request;
    *request.add_operations() = op;
    return Put(request);
  }

  grpc::Status Lookup(const std::string& target, const std::string& source,
                      v1::LookupResponse* response, v1::TimeMode mode = v1::TIME_MODE_LATEST,
                      int64_t time_ns = 0) {
    v1::LookupRequest request;
    request.set_target_frame(target);
    request.set_source_frame(source);
    request.set_mode(mode);
    if (mode == v1::TIME_MODE_AT) *request.mutable_time() = Stamp(time_ns);
    grpc::ClientContext context;
    return stub_->Lookup(&context, request, response);
  }

  int64_t Revision() {
    v1::GetStatsResponse stats;
    grpc::ClientContext context;
    EXPECT_GRPC_OK(stub_->GetStats(&context, {}, &stats));
    return stats.revision();
  }
};

}  // namespace frametree::testing

#endif  // FRAMETREE_TESTS_SERVICE_FRAMETREE_SERVICE_FIXTURE_H_
