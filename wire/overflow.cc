#include "wire/overflow.h"

#include <string>

#include "absl/strings/str_cat.h"
#include "wire/error_detail.h"

namespace frametree::wire {

absl::Status LookupOverflow(const Snapshot& snapshot, const LookupSpec& spec) {
  v1::ErrorDetail detail;
  detail.set_revision(snapshot.revision());
  std::string where = "";
  if (spec.fixed_frame.empty()) {
    LookupOptions options = spec.options;
    options.want_path = true;
    absl::StatusOr<LookupResult> full =
        snapshot.Lookup(spec.target, spec.source, spec.time, options);
    // The path runs from the source to the target: the first prefix X_{path[k], source} that is
    // not finite ends at the edge between path[k-1] and path[k].
    const std::vector<std::string>& path = full.ok() ? full->path : std::vector<std::string>();
    for (size_t k = 1; k < path.size(); ++k) {
      absl::StatusOr<LookupResult> prefix =
          snapshot.Lookup(path[k], path[0], spec.time, spec.options);
      if (prefix.ok() && IsFinite(prefix->X_TS)) continue;
      absl::StatusOr<FrameRecord> child = snapshot.GetFrame(path[k], false);
      const std::string& edge = child.ok() && child->parent == path[k - 1] ? path[k] : path[k - 1];
      detail.set_edge(edge);
      detail.set_frame(edge);
      where = absl::StrCat(" at the edge '", edge, "' (named by its child frame)");
      break;
    }
  }
  return WithDetail(absl::OutOfRangeError(absl::StrCat(
                        "X_", spec.target, "_", spec.source,
                        " is not finite: the product of the path's transforms overflows double",
                        where, "; the translations on the path add up to more than 1.8e308 m")),
                    detail);
}

absl::Status ResultOverflow(absl::string_view field, absl::string_view what) {
  v1::ErrorDetail detail;
  detail.set_field(std::string(field));
  return WithDetail(
      absl::OutOfRangeError(absl::StrCat(field, ": ", what,
                                         " is not finite (overflows double: magnitudes beyond "
                                         "1.8e308)")),
      detail);
}

}  // namespace frametree::wire
