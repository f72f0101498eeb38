// ListFrames on one snapshot: the frames under a root (every frame: no root), parents first,
// as far as the caller may read them.
#ifndef FRAMETREE_SERVER_LIST_FRAMES_H_
#define FRAMETREE_SERVER_LIST_FRAMES_H_

#include "absl/status/status.h"
#include "frametree/core/frame_tree.h"
#include "frametree/v1/frametree.pb.h"
#include "server/auth.h"

namespace frametree::server {

// The request's root must be a valid frame name when given.
absl::Status CheckListFrames(const v1::ListFramesRequest& request);
// Fills `response` with the frames the caller may read; a root the caller may not read answers
// alike whether it exists or not.
absl::Status ListReadableFrames(const Snapshot& snapshot, const Caller& caller,
                                const v1::ListFramesRequest& request,
                                v1::ListFramesResponse* response);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_LIST_FRAMES_H_
