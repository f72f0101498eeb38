// The structured part of a frame-tree error, filled beside the absl::Status a call returns (a
// caller passes one in): what a server needs for its wire error detail, without parsing the
// message.
#ifndef FRAMETREE_CORE_ERROR_DETAIL_H_
#define FRAMETREE_CORE_ERROR_DETAIL_H_

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "frametree/core/frame_tree_types.h"

namespace frametree {

struct ErrorDetail {
  // The frame the error is about (a lookup out of range: its first offending edge, named by
  // its child frame).
  std::string frame;
  // A lookup out of range: the offending edges (child frame names), in walk order.
  std::vector<std::string> edges;
  // A lookup out of range: the time asked for, or the common time chosen (unset for LATEST).
  std::optional<TimeNs> time_ns;
  // A lookup out of range: the stamps of the first offending edge's oldest and newest samples
  // (unset when it has none).
  std::optional<TimeNs> available_from;
  std::optional<TimeNs> available_until;

  // A write refused by one operation of its batch: that operation's index, and the index of
  // its pose when one pose is at fault.
  std::optional<std::size_t> op;
  std::optional<std::size_t> pose;
  // The part of the operation at fault, when it is one of these.
  enum class Field { kNone, kName, kParent, kPose };
  Field field = Field::kNone;
  // The message after the field it names (the status reads "ops[3].parent" + reason), without
  // `example_frame`.
  std::string reason;
  // A frame the reason names as an example (a child that blocks a delete), set apart so that a
  // server can leave it out for a caller that may not read it.
  std::string example_frame;
  std::size_t example_at = 0;  // where in `reason` it goes

  // `reason`, with " (e.g. 'example_frame')" at example_at when asked and there is one.
  std::string Reason(bool with_example) const {
    if (!with_example || example_frame.empty()) return reason;
    std::string out = reason;
    out.insert(example_at, " (e.g. '" + example_frame + "')");
    return out;
  }
};

}  // namespace frametree

#endif  // FRAMETREE_CORE_ERROR_DETAIL_H_
