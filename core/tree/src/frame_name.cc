#include "frametree/core/frame_name.h"

#include <string>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"

namespace frametree {
namespace {

// A printable, bounded rendering of a (possibly invalid) name for error messages.
std::string Quoted(absl::string_view name) {
  constexpr std::size_t kShown = 64;
  if (name.size() <= kShown) return absl::StrCat("'", absl::CHexEscape(name), "'");
  return absl::StrCat("'", absl::CHexEscape(name.substr(0, kShown)), "...' (", name.size(),
                      " bytes)");
}

}  // namespace

absl::Status ValidateFrameName(absl::string_view name, absl::string_view field) {
  if (name.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": frame name is empty (a name has 1 to ",
                                                   kMaxFrameNameBytes, " bytes)"));
  }
  if (name.size() > kMaxFrameNameBytes) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": frame name ", Quoted(name), " is longer than ", kMaxFrameNameBytes, " bytes"));
  }
  for (std::size_t i = 0; i < name.size(); ++i) {
    if (!IsFrameNameChar(name[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ": frame name ", Quoted(name),
                       " has a character outside [A-Za-z0-9_./:-] at byte ", i));
    }
  }
  if (name.front() == '/') {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": frame name ", Quoted(name), " starts with '/'"));
  }
  if (name.find("//") != absl::string_view::npos) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": frame name ", Quoted(name), " contains '//'"));
  }
  return absl::OkStatus();
}

}  // namespace frametree
