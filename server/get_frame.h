// GetFrame on one snapshot: one frame, its parent, history limits and samples.
#ifndef FRAMETREE_SERVER_GET_FRAME_H_
#define FRAMETREE_SERVER_GET_FRAME_H_

#include "absl/status/status.h"
#include "frametree/core/frame_tree.h"
#include "frametree/v1/frametree.pb.h"
#include "server/auth.h"

namespace frametree::server {

// Before any read: a valid frame name that the caller may read.
absl::Status CheckGetFrame(const Caller& caller, const v1::GetFrameRequest& request);
// Fills `response` with the named frame; an error names the frame and the field.
absl::Status ReadFrame(const Snapshot& snapshot, const v1::GetFrameRequest& request,
                       v1::GetFrameResponse* response);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_GET_FRAME_H_
