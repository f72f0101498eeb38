// Which samples of a dynamic edge a revision sees: its node's view plus the in-place appends
// tagged with revisions up to it, trimmed as those commits trimmed them.
#ifndef FRAMETREE_TREE_INTERNAL_HISTORY_H_
#define FRAMETREE_TREE_INTERNAL_HISTORY_H_

#include <algorithm>
#include <cstdint>
#include <limits>

#include "frametree/core/frame_tree_types.h"
#include "frametree/core/rigid_transform.h"
#include "internal/frame_node.h"
#include "internal/sample_buffer.h"

namespace frametree {
namespace tree_internal {

// a - b, saturated to the int64 range.
inline TimeNs SaturatingSub(TimeNs a, TimeNs b) {
  TimeNs out;
  if (__builtin_sub_overflow(a, b, &out)) {
    return b < 0 ? std::numeric_limits<TimeNs>::max() : std::numeric_limits<TimeNs>::min();
  }
  return out;
}

// A dynamic edge's samples as one revision sees them: the node's view plus the slots appended
// after it (by commits that changed no node) whose revision tag is <= that revision, trimmed
// by the edge's limits as each of those commits trimmed it.
struct EdgeView {
  const SampleBuffer* buffer = nullptr;
  uint32_t begin = 0;
  uint32_t end = 0;

  uint32_t size() const { return end - begin; }
  bool empty() const { return end == begin; }
  const TimeNs* stamps() const { return buffer->stamps() + begin; }
  TimeNs stamp(uint32_t i) const { return buffer->stamps()[begin + i]; }
  const RigidTransform& pose(uint32_t i) const { return buffer->poses()[begin + i]; }
  TimeNs oldest() const { return stamp(0); }
  TimeNs newest() const { return stamp(size() - 1); }
  // The last slot's revision and commit time (only when it is past the node's view).
  int64_t newest_revision() const { return buffer->revision(end - 1); }
  TimeNs newest_arrival() const { return buffer->arrivals()[end - 1]; }
};

// The end of the slots of `h` visible at `revision`, given the buffer's current size: slots
// after h.end carry increasing tags, so the visible ones are a prefix of them.
inline uint32_t VisibleEnd(const HistoryView& h, uint32_t size, int64_t revision) {
  const SampleBuffer* b = h.buffer.get();
  if (size == h.end || b->revision(size - 1) <= revision) return size;
  uint32_t lo = h.end, hi = size - 1;  // the first slot with a tag > revision is in [lo, hi]
  while (lo < hi) {
    const uint32_t mid = lo + (hi - lo) / 2;
    if (b->revision(mid) <= revision) {
      lo = mid + 1;
    } else {
      hi = mid;
    }
  }
  return lo;
}

// The window and count trim of a view whose newest slot is end - 1 (stamps strictly increase
// after the node's view, so trimming once equals trimming after every append).
inline uint32_t TrimmedBegin(const SampleBuffer* b, uint32_t begin, uint32_t end,
                             const HistoryLimits& limits) {
  const TimeNs* stamps = b->stamps();
  const TimeNs cutoff = SaturatingSub(stamps[end - 1], limits.window_ns);
  begin = static_cast<uint32_t>(std::lower_bound(stamps + begin, stamps + end, cutoff) - stamps);
  const uint32_t max = static_cast<uint32_t>(limits.max_samples);
  if (end - begin > max) begin = end - max;
  return begin;
}

inline EdgeView ResolveHistory(const FrameNode& n, int64_t revision) {
  const HistoryView& h = n.history;
  EdgeView v;
  if (!h.buffer) return v;
  v.buffer = h.buffer.get();
  v.begin = h.begin;
  v.end = h.end;
  const uint32_t size = v.buffer->size();
  if (size == h.end) return v;
  v.end = VisibleEnd(h, size, revision);
  if (v.end != h.end) v.begin = TrimmedBegin(v.buffer, h.begin, v.end, n.info->history);
  return v;
}

// The frame's last modifying revision and last pose arrival as `revision` sees them.
inline int64_t ModifiedAt(const FrameNode& n, const EdgeView& v) {
  return v.end > n.history.end ? v.newest_revision() : n.modified_revision;
}
inline TimeNs ArrivalAt(const FrameNode& n, const EdgeView& v) {
  return v.end > n.history.end ? v.newest_arrival() : n.last_arrival_ns;
}

}  // namespace tree_internal
}  // namespace frametree

#endif  // FRAMETREE_TREE_INTERNAL_HISTORY_H_
