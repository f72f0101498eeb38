// The walk from two frames up to their nearest common ancestor, which every path query
// (lookups, path edges, pair watches) takes, and the one error for frames in different trees.
#ifndef FRAMETREE_TREE_INTERNAL_PATH_WALK_H_
#define FRAMETREE_TREE_INTERNAL_PATH_WALK_H_

#include "absl/base/attributes.h"
#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/frame_tree_types.h"
#include "internal/frame_node.h"
#include "internal/snapshot_data.h"

namespace frametree {
namespace tree_internal {

enum class WalkEnd {
  kJoined,        // the walk reached the nearest common ancestor
  kStopped,       // a visitor returned false
  kDisconnected,  // the frames are in different trees
};

struct WalkResult {
  WalkEnd end;
  // kJoined: both the nearest common ancestor. kDisconnected: the roots of the source's and
  // the target's trees. kStopped: the frames the walk had reached.
  FrameId source_top;
  FrameId target_top;
};

// Visits the edges (child frames) between `source` and `target` in walk order: the deeper
// side first until both are at one depth, then both sides a step at a time, source first.
// on_source(id, node) and on_target(id, node) return false to stop the walk.
template <typename OnSource, typename OnTarget>
ABSL_ATTRIBUTE_ALWAYS_INLINE inline WalkResult WalkPath(const NodeTable& nodes, FrameId target,
                                                        FrameId source, OnSource&& on_source,
                                                        OnTarget&& on_target) {
  FrameId ia = source, ib = target;
  const FrameNode* a = &nodes[ia];
  const FrameNode* b = &nodes[ib];
  while (a->depth > b->depth) {
    if (!on_source(ia, *a)) return {WalkEnd::kStopped, ia, ib};
    ia = a->parent;
    a = &nodes[ia];
  }
  while (b->depth > a->depth) {
    if (!on_target(ib, *b)) return {WalkEnd::kStopped, ia, ib};
    ib = b->parent;
    b = &nodes[ib];
  }
  while (ia != ib) {
    if (a->parent == kNoFrame) return {WalkEnd::kDisconnected, ia, ib};
    if (!on_source(ia, *a) || !on_target(ib, *b)) return {WalkEnd::kStopped, ia, ib};
    ia = a->parent;
    a = &nodes[ia];
    ib = b->parent;
    b = &nodes[ib];
  }
  return {WalkEnd::kJoined, ia, ib};
}

// The edges of the path: up_s from the source up to the nearest common ancestor, up_t from the
// target up to it (both in walk order).
template <typename EdgeIds>
WalkResult CollectPath(const NodeTable& nodes, FrameId target, FrameId source, EdgeIds* up_s,
                       EdgeIds* up_t) {
  return WalkPath(
      nodes, target, source,
      [&](FrameId e, const FrameNode&) {
        up_s->push_back(e);
        return true;
      },
      [&](FrameId e, const FrameNode&) {
        up_t->push_back(e);
        return true;
      });
}

// FAILED_PRECONDITION for a path between frames in different trees, naming both roots.
inline absl::Status DisconnectedError(const Snapshot& snap, FrameId target, FrameId source,
                                      const WalkResult& walk) {
  return absl::FailedPreconditionError(absl::StrCat(
      "frames '", snap.Name(target), "' and '", snap.Name(source),
      "' are not connected: they are in different trees, with roots '", snap.Name(walk.target_top),
      "' and '", snap.Name(walk.source_top), "' (revision ", snap.revision(), ")"));
}

}  // namespace tree_internal
}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_PATH_WALK_H_
