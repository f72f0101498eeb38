// The errors of a write as the client wrote it: the core names a batch's operations by their
// index in the core batch ("ops[3].parent", "ops[3].poses[1]", with that structure in its
// ErrorDetail); the client sent "operations[3].upsert.parent", "operations[3].upsert.samples[1]"
// or, in DeleteFrames, "names[3]". These compose such an error's message from the structure
// and fill the wire ErrorDetail's field and frame.
#ifndef FRAMETREE_SERVER_WRITE_ERRORS_H_
#define FRAMETREE_SERVER_WRITE_ERRORS_H_

#include <functional>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "frametree/core/error_detail.h"
#include "frametree/v1/frametree.pb.h"

namespace frametree::server {

// Whether the caller may read a frame: a refused write never names a frame it may not.
using MayRead = std::function<bool(absl::string_view frame)>;

// `core`: what the tree filled in beside `status` (empty for an error not about an operation).
absl::Status WireWriteError(const absl::Status& status, const ErrorDetail& core,
                            const v1::PutFramesRequest& request, const MayRead& may_read);
absl::Status WireWriteError(const absl::Status& status, const ErrorDetail& core,
                            const v1::DeleteFramesRequest& request, const MayRead& may_read);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_WRITE_ERRORS_H_
