// A write waiting to be committed, as the server's write path and the replicated store queue
// it: a batch (with its check and its answer) or a TTL sweep.
#ifndef FRAMETREE_STORE_WRITE_JOB_H_
#define FRAMETREE_STORE_WRITE_JOB_H_

#include <functional>
#include <memory>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "frametree/core/frame_tree.h"

namespace frametree::store {

// A write's answer: its event, or the error (nothing applied).
using WriteDone = std::function<void(absl::StatusOr<std::shared_ptr<const ChangeEvent>>)>;
// Runs on the revision a batch is staged on, just before it is staged; an error refuses the
// batch (e.g. a recursive delete reaching frames its caller may not write). It may complete
// the batch from `base` (fields a request left to keep their stored value), and must then be
// repeatable: a replicated store runs it again, on the batch as given, at every re-stage.
using WriteCheck = std::function<absl::Status(const Snapshot& base, WriteBatch& batch)>;

struct WriteJob {
  bool expiry = false;  // a TTL sweep at now_ns (no batch, no answer)
  TimeNs now_ns = 0;
  WriteBatch batch;
  WriteDone done;    // may be empty
  WriteCheck check;  // may be empty
  // May be null; else gets the structured detail of the tree's refusal before `done` runs (it
  // must outlive the answer).
  ErrorDetail* detail = nullptr;
};

// Stages `batch` on `tree`, on top of what is staged already: `check` (if set) on that base,
// the frame limit (RESOURCE_EXHAUSTED if the batch would bring the tree beyond `max_frames`),
// then the batch itself (whose refusal `detail`, when given, gets as FrameTree::Stage fills it).
absl::StatusOr<std::shared_ptr<const ChangeEvent>> StageWrite(FrameTree& tree, WriteBatch batch,
                                                              const WriteCheck& check,
                                                              int max_frames,
                                                              ErrorDetail* detail = nullptr);

}  // namespace frametree::store

#endif  // FRAMETREE_STORE_WRITE_JOB_H_
