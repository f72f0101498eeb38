// Writes on the wire: PutFramesRequest / DeleteFramesRequest <-> the core's WriteBatch. Every
// field is checked; errors are INVALID_ARGUMENT (or RESOURCE_EXHAUSTED over a limit) naming
// the field as sent ("operations[2].upsert.pose.rotation_translation.rotation") and the frame.
#ifndef FRAMETREE_WIRE_WRITE_BATCH_H_
#define FRAMETREE_WIRE_WRITE_BATCH_H_

#include <cstddef>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/frame_tree_types.h"
#include "frametree/v1/frametree.pb.h"

namespace frametree::wire {

// Limits on the size of a request (the server sets them from its flags).
struct RequestLimits {
  int max_batch_operations = 10'000;
  int max_samples_per_frame_op = 10'000;
  int max_lookups_per_batch = 100'000;
  int max_compose_terms = 10'000;
};

// The fields of an upsert the request left unset keep the stored frame's values, which are
// known only on the revision the batch applies to: the conversion puts provisional values in
// (parent "", the kind a new frame would get, the tree's default history limits) and lists
// the upserts that need ResolveUnset.
struct UnsetFields {
  size_t op = 0;                // the index in the batch
  bool parent = false;          // keep the parent (a new frame: a root)
  bool kind = false;            // keep the kind (a new frame: the provisional one)
  bool history_window = false;  // history limits set, but not their window: keep it
  bool max_samples = false;     // ... or not their sample count: keep it
};
absl::StatusOr<WriteBatch> FromProto(const v1::PutFramesRequest& request,
                                     const RequestLimits& limits,
                                     std::vector<UnsetFields>* unset = nullptr);
absl::StatusOr<WriteBatch> FromProto(const v1::DeleteFramesRequest& request,
                                     const RequestLimits& limits,
                                     std::vector<UnsetFields>* unset = nullptr);
// Fills the unset fields of `batch` from `base` (the frame as stored), or, for a frame that
// does not exist there, with a new frame's values (`defaults`: the tree's history limits).
// Repeatable: it overwrites what an earlier run filled in.
void ResolveUnset(const Snapshot& base, const HistoryLimits& defaults,
                  const std::vector<UnsetFields>& unset, WriteBatch& batch);

// A batch as a client sends it (every field set). INVALID_ARGUMENT for a static frame with
// more than one pose.
absl::Status ToProto(const WriteBatch& batch, v1::PutFramesRequest* out);

}  // namespace frametree::wire

#endif  // FRAMETREE_WIRE_WRITE_BATCH_H_
