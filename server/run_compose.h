// Compose on one snapshot: the product of the request's terms, left to right, normalized.
#ifndef FRAMETREE_SERVER_RUN_COMPOSE_H_
#define FRAMETREE_SERVER_RUN_COMPOSE_H_

#include "absl/status/status.h"
#include "frametree/core/frame_tree.h"
#include "frametree/v1/frametree.pb.h"
#include "server/auth.h"
#include "wire/write_batch.h"

namespace frametree::server {

// Before any read: at least one term, no more than the server allows, and every frame a term
// names readable by the caller.
absl::Status CheckCompose(const Caller& caller, const v1::ComposeRequest& request,
                          const wire::RequestLimits& limits);
// Fills `response` with the product; OUT_OF_RANGE naming the term at which it overflows.
absl::Status RunCompose(const Snapshot& snapshot, const Caller& caller,
                        const v1::ComposeRequest& request, v1::ComposeResponse* response);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_RUN_COMPOSE_H_
