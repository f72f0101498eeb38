// What a retained revision pins beyond its successor, for the byte bound of retention
// (FrameTreeOptions::retained_bytes): its change event, and the nodes, names and samples the
// next revision replaced (freed once the revision is dropped, the older ones being gone). An
// estimate from capacities, computed in O(what the write touched), never by walking the tree.
#ifndef FRAMETREE_TREE_INTERNAL_RETAINED_BYTES_H_
#define FRAMETREE_TREE_INTERNAL_RETAINED_BYTES_H_

#include <cstddef>
#include <variant>

#include "frametree/core/frame_tree_types.h"
#include "internal/allocation_bytes.h"
#include "internal/frame_node.h"

namespace frametree {
namespace tree_internal {

inline std::size_t FrameInfoBytes(const FrameInfo& info) {
  return SharedBlockBytes<FrameInfo>() + StringHeapBytes(info.name) +
         StringHeapBytes(info.authority);
}

// What `old` holds that `now` (the same slot in the next revision) no longer shares.
inline std::size_t ReplacedNodeBytes(const FrameNode& old, const FrameNode& now) {
  std::size_t bytes = 0;
  if (old.static_pose && old.static_pose.get() != now.static_pose.get()) {
    bytes += old.static_pose->AllocatedBytes() + kAllocationOverhead;
  }
  if (old.history.buffer && old.history.buffer.get() != now.history.buffer.get()) {
    bytes += old.history.buffer->AllocatedBytes() + kAllocationOverhead;
  }
  if (old.info && old.info != now.info) bytes += FrameInfoBytes(*old.info);
  return bytes;
}

// A change event with its batch and change list.
inline std::size_t EventBytes(const ChangeEvent& e) {
  std::size_t bytes = SharedBlockBytes<ChangeEvent>() + StringHeapBytes(e.authority) +
                      StringHeapBytes(e.batch.authority) + VectorHeapBytes(e.batch.ops) +
                      VectorHeapBytes(e.changes);
  for (const FrameOp& op : e.batch.ops) {
    if (const auto* put = std::get_if<PutFrame>(&op)) {
      bytes +=
          StringHeapBytes(put->name) + StringHeapBytes(put->parent) + VectorHeapBytes(put->poses);
    } else if (const auto* move = std::get_if<MoveFrame>(&op)) {
      bytes += StringHeapBytes(move->name);
    } else {
      bytes += StringHeapBytes(std::get<DeleteFrame>(op).name);
    }
  }
  for (const FrameChange& c : e.changes) {
    bytes += StringHeapBytes(c.frame) + StringHeapBytes(c.parent);
  }
  return bytes;
}

}  // namespace tree_internal
}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_RETAINED_BYTES_H_
