// Metadata keys of the frametree.v1 API that both ends read (a header-only list).
#ifndef FRAMETREE_WIRE_METADATA_H_
#define FRAMETREE_WIRE_METADATA_H_

namespace frametree::wire {

// Initial metadata of a WatchTree stream, value "1": this server sends a snapshot as parts, the
// last with snapshot_complete. Without it (an older server) a snapshot is one event, whole.
inline constexpr char kSnapshotPartsMetadata[] = "frametree-snapshot-parts";
// Initial metadata of a WatchTree stream: the server's incarnation (GetStatsResponse.incarnation).
// A mirror resumes only on the incarnation it has; on another one it starts afresh.
inline constexpr char kIncarnationMetadata[] = "frametree-incarnation";

}  // namespace frametree::wire

#endif  // FRAMETREE_WIRE_METADATA_H_
