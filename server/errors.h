// absl::Status -> grpc::Status at the edge, with machine-readable details: every error the
// server sends carries a google.rpc.Status (in the grpc-status-details-bin trailer) whose
// details hold one frametree.v1.ErrorDetail (frame, edge, field, time range, revision).
#ifndef FRAMETREE_SERVER_ERRORS_H_
#define FRAMETREE_SERVER_ERRORS_H_

#include <grpcpp/grpcpp.h>

#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "frametree/v1/frametree.pb.h"

namespace frametree::server {

// The type URL of the ErrorDetail payload on an absl::Status and inside google.rpc.Status.
inline constexpr absl::string_view kErrorDetailTypeUrl =
    "type.googleapis.com/frametree.v1.ErrorDetail";

// Returns `status` with `detail` merged into its ErrorDetail payload (fields already set win).
absl::Status WithDetail(absl::Status status, const v1::ErrorDetail& detail);
// INVALID_ARGUMENT "<field>: <reason>" (with "frame '<frame>': " first when a frame is known),
// with field and frame in the detail.
absl::Status InvalidField(absl::string_view field, absl::string_view frame,
                          absl::string_view reason);

// The detail of a status (code and message filled in from the status itself).
v1::ErrorDetail DetailOf(const absl::Status& status);
// The grpc::Status to send, with the serialized google.rpc.Status as its details.
grpc::Status ToGrpcStatus(const absl::Status& status);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_ERRORS_H_
