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

// `text` as valid UTF-8 of at most `max_bytes` bytes: every byte that does not start a
// well-formed sequence becomes U+FFFD, and the text is cut on a code point boundary. Every
// string the server puts into a response passes through this (ErrorDetail's strings,
// google.rpc.Status.message), so that no client fails to parse a reply.
std::string ValidUtf8(absl::string_view text, size_t max_bytes = 4096);

// RESOURCE_EXHAUSTED "<field>: <count> entries, more than the server's limit of <limit>", with
// the field in the detail.
absl::Status TooManyEntries(absl::string_view field, int count, int limit);

// The detail of a status (code and message filled in from the status itself; its strings
// made valid UTF-8).
v1::ErrorDetail DetailOf(const absl::Status& status);
// The grpc::Status to send, with the serialized google.rpc.Status as its details.
grpc::Status ToGrpcStatus(const absl::Status& status);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_ERRORS_H_
