// Lookups on the wire: a LookupRequest parsed into what the core's Snapshot::Lookup takes (a
// LookupSpec), a LookupResult as a LookupResponse, and the enums of a lookup's time and
// interpolation in both directions.
#ifndef FRAMETREE_WIRE_LOOKUP_H_
#define FRAMETREE_WIRE_LOOKUP_H_

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/frame_tree_types.h"
#include "frametree/v1/frametree.pb.h"

namespace frametree::wire {

struct LookupSpec {
  std::string target;
  std::string source;
  LookupTime time;
  // Time travel: set when the request names a fixed frame.
  std::string fixed_frame;
  LookupTime source_time;
  LookupOptions options;
  // The request field the lookup came from ("" for a Lookup, "lookups[3]", "terms[1].lookup"):
  // errors name their fields under it.
  std::string field;
};

// Checks every field of `request` (frame names, mode and time, time travel, interpolation,
// at_revision); errors name their field under `field`.
absl::StatusOr<LookupSpec> FromProto(const v1::LookupRequest& request, absl::string_view field);
void ToProto(const LookupResult& result, v1::LookupResponse* out);
// A reply read back (INTERNAL if it carries no transform).
absl::StatusOr<LookupResult> FromProto(const v1::LookupResponse& response);

// UNSPECIFIED reads as LATEST, and as SCLERP.
absl::StatusOr<LookupTime::Mode> ModeFromProto(v1::TimeMode mode, absl::string_view field);
v1::TimeMode ToProto(LookupTime::Mode mode);
absl::StatusOr<Interpolation> InterpolationFromProto(v1::Interpolation value,
                                                     absl::string_view field);
v1::Interpolation ToProto(Interpolation interpolation);

}  // namespace frametree::wire

#endif  // FRAMETREE_WIRE_LOOKUP_H_
