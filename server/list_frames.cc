#include "server/list_frames.h"

#include <vector>

#include "server/errors.h"
#include "wire/frame_record.h"

namespace frametree::server {

absl::Status CheckListFrames(const v1::ListFramesRequest& request) {
  if (request.root().empty()) return absl::OkStatus();
  return CheckFrameName(request.root(), "root");
}

absl::Status ListReadableFrames(const Snapshot& snapshot, const Caller& caller,
                                const v1::ListFramesRequest& request,
                                v1::ListFramesResponse* response) {
  absl::StatusOr<std::vector<FrameRecord>> frames = snapshot.ListFrames(request.root(), true);
  if (!frames.ok() && frames.status().code() == absl::StatusCode::kNotFound &&
      !caller.MayRead(request.root())) {
    frames = std::vector<FrameRecord>();
  }
  if (!frames.ok()) return FrameError(frames.status(), request.root(), "root");
  wire::SortParentsFirst(*frames);
  response->set_revision(snapshot.revision());
  // A caller limited to prefixes sees only the frames it may read.
  for (const FrameRecord& frame : *frames) {
    if (caller.MayRead(frame.name)) wire::ToProto(frame, response->add_frames());
  }
  return absl::OkStatus();
}

}  // namespace frametree::server
