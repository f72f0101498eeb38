// One frame as a snapshot stores it: the hot fields of the lookup walk and its shared settings.
#ifndef FRAMETREE_TREE_INTERNAL_FRAME_NODE_H_
#define FRAMETREE_TREE_INTERNAL_FRAME_NODE_H_

#include <memory>
#include <optional>
#include <string>

#include "frametree/core/frame_tree_types.h"
#include "frametree/core/rigid_transform.h"
#include "internal/sample_buffer.h"

namespace frametree {
namespace tree_internal {

// The rarely-read part of a frame, shared between revisions until it changes.
struct FrameInfo {
  std::string name;
  std::string authority;
  std::optional<TimeNs> ttl_ns;
  HistoryLimits history;
};

// One frame as a snapshot sees it. The hot fields of the lookup walk come first.
struct FrameNode {
  FrameId parent = kNoFrame;
  int32_t depth = 0;
  bool alive = false;
  FrameKind kind = FrameKind::kStatic;
  int32_t child_count = 0;
  // The pose a latest lookup uses: a static frame's X_PC, or a dynamic frame's newest sample
  // in `history` (nullptr when its history is empty) and its stamp, so the walk reads one node
  // per edge (and the buffer's size, to see appends made after the node was built).
  // Derived: set by TreeWriter::Finish for every node the write touched (see
  // PersistentTable::Builder::ForEachOwned).
  const RigidTransform* newest_pose = nullptr;
  TimeNs newest_stamp = 0;
  SampleRef static_pose;  // static frames: X_PC, in a one-slot buffer (keeps the node small)
  HistoryView history;    // dynamic frames
  int64_t modified_revision = 0;
  TimeNs last_arrival_ns = 0;
  std::shared_ptr<const FrameInfo> info;

  // A static frame's X_PC (the identity if none was set).
  const RigidTransform& static_X_PC() const {
    static const RigidTransform kIdentity = RigidTransform::Identity();
    return static_pose ? static_pose->poses()[0] : kIdentity;
  }
  void set_static_X_PC(const RigidTransform& X_PC) {
    static_pose = SampleBuffer::Create(1, 0);
    static_pose->Append(0, X_PC, 0, 0);
  }
  // Whether the expiry sweep looks at it: alive, dynamic, with a TTL (ttl_set.h holds these).
  bool has_ttl() const { return alive && kind == FrameKind::kDynamic && info->ttl_ns.has_value(); }
};

}  // namespace tree_internal
}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_FRAME_NODE_H_
