// The structured part of a frame-tree error, filled beside the absl::Status a call returns (a
// caller passes one in): what a server needs for its wire error detail, without parsing the
// message.
#ifndef FRAMETREE_CORE_ERROR_DETAIL_H_
#define FRAMETREE_CORE_ERROR_DETAIL_H_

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
};

}  // namespace frametree

#endif  // FRAMETREE_CORE_ERROR_DETAIL_H_
