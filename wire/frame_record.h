// Frames on the wire: a stored FrameRecord as a v1.Frame, the tree's change events as
// WatchTreeEvents, and the order in which replies list frames.
#ifndef FRAMETREE_WIRE_FRAME_RECORD_H_
#define FRAMETREE_WIRE_FRAME_RECORD_H_

#include <vector>

#include "frametree/core/frame_tree.h"
#include "frametree/core/frame_tree_types.h"
#include "frametree/v1/frametree.pb.h"

namespace frametree::wire {

v1::FrameKind ToProto(FrameKind kind);
// UNSPECIFIED reads as static.
FrameKind FrameKindFromProto(v1::FrameKind kind);

// Orders frames by depth (parents before children), by name within a depth when they came
// sorted by name: the order of ListFramesResponse.frames and of a snapshot event.
void SortParentsFirst(std::vector<FrameRecord>& frames);
void ToProto(const FrameRecord& record, v1::Frame* out);
v1::FrameChange::Kind ToProto(ChangeKind kind);
// The event with each changed frame as of `after` (the snapshot at the event's revision;
// nullptr or a frame gone: its name and parent only) and the samples the event wrote.
void ToProto(const ChangeEvent& event, const Snapshot* after, v1::WatchTreeEvent* out);

}  // namespace frametree::wire

#endif  // FRAMETREE_WIRE_FRAME_RECORD_H_
