// google.protobuf.Timestamp / Duration <-> TimeNs (int64 nanoseconds since the Unix epoch).
// The FromProto functions check what a client sent and name `field` in their errors; the
// From{Timestamp,Duration} ones read what a server wrote, which is in range by construction.
#ifndef FRAMETREE_WIRE_TIME_H_
#define FRAMETREE_WIRE_TIME_H_

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "frametree/core/frame_tree_types.h"
#include "google/protobuf/duration.pb.h"
#include "google/protobuf/timestamp.pb.h"

namespace frametree::wire {

// Timestamps must have 0 <= nanos < 1e9 and fit int64 nanoseconds (years 1678-2262).
absl::StatusOr<TimeNs> FromProto(const google::protobuf::Timestamp& t, absl::string_view field);
// Floor division: nanos is never negative, also before 1970.
google::protobuf::Timestamp ToTimestamp(TimeNs t);
TimeNs FromTimestamp(const google::protobuf::Timestamp& t);

// Durations must be >= 0, with nanos of the same sign as seconds, and fit int64 nanoseconds.
absl::StatusOr<TimeNs> FromProto(const google::protobuf::Duration& d, absl::string_view field);
google::protobuf::Duration ToDuration(TimeNs d);
TimeNs FromDuration(const google::protobuf::Duration& d);

}  // namespace frametree::wire

#endif  // FRAMETREE_WIRE_TIME_H_
