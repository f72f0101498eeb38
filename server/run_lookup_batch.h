// LookupBatch on one snapshot: every entry is run like a unary Lookup and answers with its
// result or its own error; the batch itself fails only before it runs (too many entries).
#ifndef FRAMETREE_SERVER_RUN_LOOKUP_BATCH_H_
#define FRAMETREE_SERVER_RUN_LOOKUP_BATCH_H_

#include "absl/status/status.h"
#include "frametree/core/frame_tree.h"
#include "frametree/v1/frametree.pb.h"
#include "server/auth.h"
#include "wire/write_batch.h"

namespace frametree::server {

// RESOURCE_EXHAUSTED when the batch holds more lookups than the server allows.
absl::Status CheckLookupBatch(const v1::LookupBatchRequest& request,
                              const wire::RequestLimits& limits);
// Fills `response` with one result per lookup, in request order.
void RunLookupBatch(const Snapshot& snapshot, const Caller& caller,
                    const v1::LookupBatchRequest& request, v1::LookupBatchResponse* response);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_RUN_LOOKUP_BATCH_H_
