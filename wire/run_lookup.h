// A parsed lookup (wire::LookupSpec) run on a snapshot. Its errors carry the ErrorDetail a
// client needs to act: the frame not found or not connected, the edge out of range with the
// interval it has samples for, the revision read; a result that overflows double is
// OUT_OF_RANGE naming the edge.
#ifndef FRAMETREE_WIRE_RUN_LOOKUP_H_
#define FRAMETREE_WIRE_RUN_LOOKUP_H_

#include "absl/status/statusor.h"
#include "frametree/core/frame_tree.h"
#include "wire/lookup.h"

namespace frametree::wire {

absl::StatusOr<LookupResult> RunLookup(const Snapshot& snapshot, const LookupSpec& spec);

}  // namespace frametree::wire

#endif  // FRAMETREE_WIRE_RUN_LOOKUP_H_
