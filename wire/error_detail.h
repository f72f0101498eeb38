// frametree.v1.ErrorDetail on an absl::Status: the machine-readable part of every error (frame,
// edge, field, time range, revision), carried as a payload under kErrorDetailTypeUrl, and the
// helpers that build the common errors of a request field.
#ifndef FRAMETREE_WIRE_ERROR_DETAIL_H_
#define FRAMETREE_WIRE_ERROR_DETAIL_H_

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "frametree/v1/frametree.pb.h"

namespace frametree::wire {

// The type URL of the ErrorDetail payload on an absl::Status and inside google.rpc.Status.
inline constexpr absl::string_view kErrorDetailTypeUrl =
    "type.googleapis.com/frametree.v1.ErrorDetail";

// Returns `status` with `detail` merged into its ErrorDetail payload (fields already set win).
absl::Status WithDetail(absl::Status status, const v1::ErrorDetail& detail);
// INVALID_ARGUMENT "<field>: <reason>" (with "frame '<frame>': " first when a frame is known),
// with field and frame in the detail.
absl::Status InvalidField(absl::string_view field, absl::string_view frame,
                          absl::string_view reason);
// `status` about the frame a request field names, with both in its detail.
absl::Status FrameError(const absl::Status& status, absl::string_view frame,
                        absl::string_view field);
// RESOURCE_EXHAUSTED "<field>: <count> entries, more than the server's limit of <limit>", with
// the field in the detail.
absl::Status TooManyEntries(absl::string_view field, int count, int limit);
// The core's ValidateFrameName, with the name (cut to valid UTF-8) and the field in the detail.
absl::Status CheckFrameName(absl::string_view name, absl::string_view field);
// A revision a request names (at_revision, expected_revision): >= 0, 0 meaning the newest.
absl::Status CheckRevision(int64_t revision, absl::string_view field);

// `text` as valid UTF-8 of at most `max_bytes` bytes: every byte that does not start a
// well-formed sequence becomes U+FFFD, and the text is cut on a code point boundary. Every
// string the server puts into a response passes through this (ErrorDetail's strings,
// google.rpc.Status.message), so that no client fails to parse a reply.
std::string ValidUtf8(absl::string_view text, size_t max_bytes = 4096);

// The ErrorDetail payload of `status` as attached, or nullopt when it has none.
std::optional<v1::ErrorDetail> PayloadDetail(const absl::Status& status);
// The detail to send for `status`: its payload with code and message filled in from the status
// itself, its strings made valid UTF-8.
v1::ErrorDetail DetailOf(const absl::Status& status);
// The status an ErrorDetail describes (a LookupBatch entry, a WatchTransform event): its code
// and message, the detail attached as the payload.
absl::Status StatusOf(const v1::ErrorDetail& detail);

}  // namespace frametree::wire

#endif  // FRAMETREE_WIRE_ERROR_DETAIL_H_
