// Per-request authorization. First the method: who calls (UNAUTHENTICATED if nobody known)
// and whether their role may call it (PERMISSION_DENIED); server/auth.h knows the credentials.
// Then, once the request's frames are known, what a caller limited to frame prefixes may touch:
// the frames it writes, the subtrees it deletes, the frames its lookups name, and what of a
// lookup's path and errors it may see.
#ifndef FRAMETREE_SERVER_REQUEST_AUTH_H_
#define FRAMETREE_SERVER_REQUEST_AUTH_H_

#include <grpcpp/grpcpp.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "frametree/core/frame_tree.h"
#include "frametree/v1/frametree.pb.h"
#include "server/auth.h"
#include "server/method.h"
#include "server/write_path.h"

namespace frametree::server {

// The least role that may call `method`.
Role RequiredRole(Method method);
// The caller of `context` and its right to call `method`; `auth` nullptr: every caller may do
// everything.
absl::StatusOr<Caller> AuthorizeMethod(const Authorizer* auth,
                                       const grpc::CallbackServerContext& context, Method method);

// The frames a batch writes must all be the caller's; per-frame history limits need admin.
absl::Status CheckWrites(const Caller& caller, const WriteBatch& batch, bool delete_request);
// A recursive delete by a caller limited to prefixes must not reach frames outside them. The
// subtree is known only on the revision the batch applies to, so this runs in the write path.
// A refusal never names a frame the caller may not read.
WritePath::Check SubtreeCheck(const Caller& caller, const WriteBatch& batch, bool delete_request);
// The frames a lookup names (target, source, fixed) must be readable by the caller.
absl::Status CheckLookup(const Caller& caller, const v1::LookupRequest& lookup,
                         absl::string_view field);
absl::Status CheckTerm(const Caller& caller, const v1::ComposeTerm& term, absl::string_view field);
// Leaves the frames the caller may not read out of a lookup's path (include_path).
void RedactPath(const Caller& caller, v1::LookupResponse* response);
// A lookup's error as the caller may see it: a frame on the path that the caller may not read
// (an edge out of range or not finite, a root of another tree) is named neither in the message
// (its quoted name becomes "(a frame outside the caller's prefixes)") nor in the ErrorDetail.
absl::Status RedactError(const Caller& caller, const absl::Status& status);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_REQUEST_AUTH_H_
