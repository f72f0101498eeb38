// The data of a snapshot behind its public face: the node table and the name index. Every
// Snapshot is a SnapshotData, so reaching it is a static cast, with no indirection.
#ifndef FRAMETREE_TREE_INTERNAL_SNAPSHOT_DATA_H_
#define FRAMETREE_TREE_INTERNAL_SNAPSHOT_DATA_H_

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "frametree/core/frame_tree.h"
#include "internal/frame_node.h"
#include "internal/name_index.h"
#include "internal/persistent_table.h"
#include "internal/ttl_set.h"

namespace frametree {
namespace tree_internal {

using NodeTable = PersistentTable<FrameNode>;

struct SnapshotData final : Snapshot {
  SnapshotData() : Snapshot(Snapshot::Key()) {}

  NodeTable nodes;
  std::shared_ptr<const NameIndex> names;
  // The frames with a TTL (alive, dynamic, ttl_ns set), for the expiry sweep; nullptr for
  // none. Shared until a write changes which frames have one (then in part: ttl_set.h).
  std::shared_ptr<const TtlSet> ttl_frames;
  // For the byte bound of retention (retained_bytes.h): what this revision's write replaced
  // of the revision before (set by the writer), its event's bytes, and the sum of both over
  // every revision up to this one since the tree was made or restored (set by Publish).
  std::size_t replaced_bytes = 0;
  std::size_t event_bytes = 0;
  uint64_t cumulative_bytes = 0;
};

inline SnapshotData& Data(Snapshot& s) { return static_cast<SnapshotData&>(s); }
inline const SnapshotData& Data(const Snapshot& s) { return static_cast<const SnapshotData&>(s); }

}  // namespace tree_internal

inline const tree_internal::SnapshotData& Snapshot::data() const {
  return tree_internal::Data(*this);
}

}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_SNAPSHOT_DATA_H_
