#include "wire/lookup.h"

#include "absl/strings/str_cat.h"
#include "frametree/core/frame_name.h"
#include "frametree/core/status_macros.h"
#include "wire/error_detail.h"
#include "wire/time.h"
#include "wire/transform.h"

namespace frametree::wire {

absl::StatusOr<LookupTime::Mode> ModeFromProto(v1::TimeMode mode, absl::string_view field) {
  switch (mode) {
    case v1::TIME_MODE_UNSPECIFIED:
    case v1::TIME_MODE_LATEST:
      return LookupTime::Mode::kLatest;
    case v1::TIME_MODE_LATEST_COMMON:
      return LookupTime::Mode::kLatestCommon;
    case v1::TIME_MODE_AT:
      return LookupTime::Mode::kAt;
    default:
      return InvalidField(field, "",
                          absl::StrCat("unknown TimeMode value ", static_cast<int>(mode)));
  }
}

v1::TimeMode ToProto(LookupTime::Mode mode) {
  switch (mode) {
    case LookupTime::Mode::kLatest:
      return v1::TIME_MODE_LATEST;
    case LookupTime::Mode::kLatestCommon:
      return v1::TIME_MODE_LATEST_COMMON;
    case LookupTime::Mode::kAt:
      return v1::TIME_MODE_AT;
  }
  return v1::TIME_MODE_UNSPECIFIED;
}

absl::StatusOr<Interpolation> InterpolationFromProto(v1::Interpolation value,
                                                     absl::string_view field) {
  switch (value) {
    case v1::INTERPOLATION_UNSPECIFIED:
    case v1::INTERPOLATION_SCLERP:
      return Interpolation::kScLerp;
    case v1::INTERPOLATION_SLERP_LERP:
      return Interpolation::kSlerpLerp;
    default:
      return InvalidField(field, "",
                          absl::StrCat("unknown Interpolation value ", static_cast<int>(value)));
  }
}

v1::Interpolation ToProto(Interpolation interpolation) {
  return interpolation == Interpolation::kSlerpLerp ? v1::INTERPOLATION_SLERP_LERP
                                                    : v1::INTERPOLATION_SCLERP;
}

absl::StatusOr<LookupSpec> FromProto(const v1::LookupRequest& request, absl::string_view field) {
  // Field names are built only for an error (LookupBatch converts thousands of valid lookups).
  auto field_of = [field](absl::string_view leaf) {
    return field.empty() ? std::string(leaf) : absl::StrCat(field, ".", leaf);
  };
  auto check_name = [&field_of](absl::string_view name, absl::string_view leaf) {
    absl::Status s = ValidateFrameName(name, leaf);
    return s.ok() ? s : CheckFrameName(name, field_of(leaf));
  };
  LookupSpec spec;
  FRAMETREE_RETURN_IF_ERROR(check_name(request.target_frame(), "target_frame"));
  FRAMETREE_RETURN_IF_ERROR(check_name(request.source_frame(), "source_frame"));
  spec.target = request.target_frame();
  spec.source = request.source_frame();
  absl::StatusOr<LookupTime::Mode> parsed_mode = ModeFromProto(request.mode(), "mode");
  if (!parsed_mode.ok()) return ModeFromProto(request.mode(), field_of("mode")).status();
  const LookupTime::Mode mode = *parsed_mode;
  spec.time.mode = mode;
  const std::string prefix = field.empty() ? "" : absl::StrCat(field, ".");
  if (mode == LookupTime::Mode::kAt) {
    if (!request.has_time()) {
      return InvalidField(absl::StrCat(prefix, "time"), "", "required with TIME_MODE_AT");
    }
    FRAMETREE_ASSIGN_OR_RETURN(spec.time.time_ns,
                               FromProto(request.time(), absl::StrCat(prefix, "time")));
  } else if (request.has_time()) {
    return InvalidField(absl::StrCat(prefix, "time"), "",
                        "set, but mode is not TIME_MODE_AT (set mode = TIME_MODE_AT)");
  }
  const bool travel = !request.fixed_frame().empty();
  if (travel) {
    FRAMETREE_RETURN_IF_ERROR(
        CheckFrameName(request.fixed_frame(), absl::StrCat(prefix, "fixed_frame")));
    if (mode != LookupTime::Mode::kAt || !request.has_source_time()) {
      return InvalidField(absl::StrCat(prefix, "fixed_frame"), "",
                          "time travel needs mode TIME_MODE_AT with `time` (the target's time) "
                          "and `source_time`");
    }
    spec.fixed_frame = request.fixed_frame();
    FRAMETREE_ASSIGN_OR_RETURN(
        TimeNs source_time, FromProto(request.source_time(), absl::StrCat(prefix, "source_time")));
    spec.source_time = LookupTime::At(source_time);
  } else if (request.has_source_time()) {
    return InvalidField(absl::StrCat(prefix, "source_time"), "",
                        "set without fixed_frame (time travel needs both)");
  }
  absl::StatusOr<Interpolation> interpolation =
      InterpolationFromProto(request.interpolation(), "interpolation");
  if (!interpolation.ok()) {
    return InterpolationFromProto(request.interpolation(), field_of("interpolation")).status();
  }
  spec.options.interpolation = *interpolation;
  spec.options.want_path = request.include_path();
  spec.field = std::string(field);
  if (request.at_revision() < 0) {
    FRAMETREE_RETURN_IF_ERROR(CheckRevision(request.at_revision(), field_of("at_revision")));
  }
  return spec;
}

void ToProto(const LookupResult& result, v1::LookupResponse* out) {
  ToProto(result.X_TS, out->mutable_transform());
  if (result.time_ns) *out->mutable_time_used() = ToTimestamp(*result.time_ns);
  out->set_revision(result.revision);
  for (const std::string& frame : result.path) out->add_path(frame);
}

absl::StatusOr<LookupResult> FromProto(const v1::LookupResponse& response) {
  LookupResult result;
  FRAMETREE_ASSIGN_OR_RETURN(result.X_TS, FromProto(response.transform()));
  if (response.has_time_used()) result.time_ns = FromTimestamp(response.time_used());
  result.revision = response.revision();
  result.path.assign(response.path().begin(), response.path().end());
  return result;
}

}  // namespace frametree::wire
