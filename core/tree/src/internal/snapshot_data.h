// The data of a snapshot behind its public face: the node table and the name index. Every
// Snapshot is a SnapshotData, so reaching it is a static cast, with no indirection.
#ifndef FRAMETREE_TREE_INTERNAL_SNAPSHOT_DATA_H_
#define FRAMETREE_TREE_INTERNAL_SNAPSHOT_DATA_H_

#include <memory>

#include "frametree/core/frame_tree.h"
#include "internal/frame_node.h"
#include "internal/name_index.h"
#include "internal/persistent_table.h"

namespace frametree {
namespace tree_internal {

using NodeTable = PersistentTable<FrameNode>;

struct SnapshotData final : Snapshot {
  SnapshotData() : Snapshot(Snapshot::Key()) {}

  NodeTable nodes;
  std::shared_ptr<const NameIndex> names;
};

inline SnapshotData& Data(Snapshot& s) { return static_cast<SnapshotData&>(s); }
inline const SnapshotData& Data(const Snapshot& s) { return static_cast<const SnapshotData&>(s); }

}  // namespace tree_internal

inline const tree_internal::SnapshotData& Snapshot::data() const {
  return tree_internal::Data(*this);
}

}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_SNAPSHOT_DATA_H_
