// Frame names: the rules every frame name in a frametree must follow.
#ifndef FRAMETREE_CORE_FRAME_NAME_H_
#define FRAMETREE_CORE_FRAME_NAME_H_

#include <cstddef>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace frametree {

// Longest allowed frame name, in bytes.
inline constexpr std::size_t kMaxFrameNameBytes = 256;

// OK when `name` is a valid frame name: 1 to 256 bytes, each of `[A-Za-z0-9_./:-]`, not
// starting with '/', and never containing "//". Otherwise INVALID_ARGUMENT naming `field`
// (e.g. "frames[3].parent"), the offending name (shortened if long) and the rule it breaks.
absl::Status ValidateFrameName(absl::string_view name, absl::string_view field = "name");

// True when `c` may appear in a frame name.
constexpr bool IsFrameNameChar(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
         c == '.' || c == '/' || c == ':' || c == '-';
}

}  // namespace frametree

#endif  // FRAMETREE_CORE_FRAME_NAME_H_
