// absl::Status <-> grpc::Status at the edge. Every error the server sends carries a
// google.rpc.Status (the grpc-status-details-bin trailer) whose details hold one
// frametree.v1.ErrorDetail; the client reads it back into the absl::Status it returns.
#ifndef FRAMETREE_WIRE_GRPC_STATUS_H_
#define FRAMETREE_WIRE_GRPC_STATUS_H_

#include <grpcpp/support/status.h>

#include "absl/status/status.h"

namespace frametree::wire {

// The grpc::Status to send, with the serialized google.rpc.Status as its details.
grpc::Status ToGrpcStatus(const absl::Status& status);
// The status a call returned: same code and message, the ErrorDetail found in the
// google.rpc.Status details (if any) attached as the payload.
absl::Status FromGrpcStatus(const grpc::Status& status);

}  // namespace frametree::wire

#endif  // FRAMETREE_WIRE_GRPC_STATUS_H_
