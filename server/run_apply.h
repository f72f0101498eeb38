// Apply on one snapshot: the request's transform X_AB, evaluated like a Compose term, applied
// to its packed points, vectors and poses.
#ifndef FRAMETREE_SERVER_RUN_APPLY_H_
#define FRAMETREE_SERVER_RUN_APPLY_H_

#include "absl/status/status.h"
#include "frametree/core/frame_tree.h"
#include "frametree/v1/frametree.pb.h"
#include "server/auth.h"

namespace frametree::server {

// Before any read: a transform whose frames the caller may read, and well-formed packed arrays.
absl::Status CheckApply(const Caller& caller, const v1::ApplyRequest& request);
// Fills `response` with X_AB and the mapped values; OUT_OF_RANGE naming the first result that
// overflows double.
absl::Status RunApply(const Snapshot& snapshot, const Caller& caller,
                      const v1::ApplyRequest& request, v1::ApplyResponse* response);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_RUN_APPLY_H_
