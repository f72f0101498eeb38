// PairWatch: whether the transform between two frames may have changed.
#include <optional>
#include <utility>
#include <vector>

#include "frametree/core/frame_tree.h"

namespace frametree {

PairSignature PairSignature::At(const Snapshot& snapshot, absl::string_view target,
                                absl::string_view source) {
  PairSignature signature;
  absl::StatusOr<std::vector<FrameId>> edges = snapshot.PathEdges(target, source);
  signature.code_ = edges.status().code();
  if (edges.ok()) {
    signature.edges_.reserve(edges->size() + 2);
    for (FrameId e : *edges) signature.edges_.emplace_back(e, snapshot.ModifiedRevision(e));
    // The endpoints themselves (an empty path still depends on them existing).
    signature.edges_.emplace_back(snapshot.Find(target), -1);
    signature.edges_.emplace_back(snapshot.Find(source), -2);
  }
  return signature;
}

bool PairWatch::Changed(const Snapshot& snapshot) {
  PairSignature signature = PairSignature::At(snapshot, target_, source_);
  const bool changed = !last_.has_value() || signature != *last_;
  last_ = std::move(signature);
  return changed;
}

}  // namespace frametree
