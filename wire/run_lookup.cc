#include "wire/run_lookup.h"

#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "wire/error_detail.h"
#include "wire/overflow.h"
#include "wire/time.h"

namespace frametree::wire {

absl::StatusOr<LookupResult> RunLookup(const Snapshot& snapshot, const LookupSpec& spec) {
  ErrorDetail core_detail;
  absl::StatusOr<LookupResult> result =
      spec.fixed_frame.empty()
          ? snapshot.Lookup(spec.target, spec.source, spec.time, spec.options, &core_detail)
          : snapshot.LookupTimeTravel(spec.target, spec.time, spec.source, spec.source_time,
                                      spec.fixed_frame, spec.options, &core_detail);
  if (result.ok()) {
    if (!IsFinite(result->X_TS)) return LookupOverflow(snapshot, spec);
    return result;
  }
  // Structured detail for the client: the edge out of range and its available interval.
  v1::ErrorDetail detail;
  detail.set_revision(snapshot.revision());
  const auto field_of = [&spec](absl::string_view leaf) {
    return spec.field.empty() ? std::string(leaf) : absl::StrCat(spec.field, ".", leaf);
  };
  if (result.status().code() == absl::StatusCode::kNotFound) {
    for (const auto& [name, leaf] :
         {std::pair{&spec.target, "target_frame"}, std::pair{&spec.source, "source_frame"},
          std::pair{&spec.fixed_frame, "fixed_frame"}}) {
      if (!name->empty() && !snapshot.Contains(*name)) {
        detail.set_frame(*name);
        detail.set_field(field_of(leaf));
        break;
      }
    }
  } else if (result.status().code() == absl::StatusCode::kFailedPrecondition) {
    // Different trees: the source cannot reach the target.
    detail.set_frame(spec.source);
    detail.set_field(field_of("source_frame"));
  }
  if (absl::IsOutOfRange(result.status())) {
    const ErrorDetail* range = &core_detail;
    if (!range->edges.empty()) {
      detail.set_edge(range->edges.front());
      detail.set_frame(range->edges.front());
      if (range->available_from && range->available_until) {
        *detail.mutable_available_from() = wire::ToTimestamp(*range->available_from);
        *detail.mutable_available_until() = wire::ToTimestamp(*range->available_until);
      }
    }
    if (range->time_ns) *detail.mutable_requested_time() = wire::ToTimestamp(*range->time_ns);
    // The time asked (TIME_MODE_AT), or the mode that chose one.
    detail.set_field(field_of(spec.time.mode == LookupTime::Mode::kAt ? "time" : "mode"));
  }
  return WithDetail(result.status(), detail);
}

}  // namespace frametree::wire
