#include "server/get_frame.h"

#include "frametree/core/status_macros.h"
#include "server/errors.h"
#include "wire/frame_record.h"

namespace frametree::server {

absl::Status CheckGetFrame(const Caller& caller, const v1::GetFrameRequest& request) {
  FRAMETREE_RETURN_IF_ERROR(CheckFrameName(request.name(), "name"));
  return caller.CheckRead(request.name(), "name");
}

absl::Status ReadFrame(const Snapshot& snapshot, const v1::GetFrameRequest& request,
                       v1::GetFrameResponse* response) {
  absl::StatusOr<FrameRecord> frame = snapshot.GetFrame(request.name(), true);
  if (!frame.ok()) return FrameError(frame.status(), request.name(), "name");
  response->set_revision(snapshot.revision());
  wire::ToProto(*frame, response->mutable_frame());
  return absl::OkStatus();
}

}  // namespace frametree::server
