#include "server/convert.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <set>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "frametree/core/frame_name.h"
#include "frametree/core/status_macros.h"
#include "server/errors.h"
#include "server/overflow.h"

namespace frametree::server {
namespace {

constexpr int64_t kNanosPerSecond = 1'000'000'000;
constexpr size_t kMaxAuthorityBytes = 256;

bool AllFinite(std::initializer_list<double> values) {
  for (double v : values) {
    if (!std::isfinite(v)) return false;
  }
  return true;
}

absl::Status CheckRevision(int64_t revision, absl::string_view field) {
  if (revision < 0) {
    return InvalidField(field, "", absl::StrCat("must be >= 0 (0 = the newest), got ", revision));
  }
  return absl::OkStatus();
}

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

// Adds the frame to an error of a nested conversion that did not know it.
absl::Status InFrame(absl::Status s, absl::string_view frame) {
  if (s.ok() || frame.empty()) return s;
  v1::ErrorDetail detail = DetailOf(s);
  if (!detail.frame().empty()) return s;
  detail.set_frame(std::string(frame));
  return WithDetail(absl::Status(s.code(), absl::StrCat("frame '", frame, "': ", s.message())),
                    detail);
}

}  // namespace

absl::Status CheckFrameName(absl::string_view name, absl::string_view field) {
  absl::Status s = ValidateFrameName(name, field);
  if (s.ok()) return s;
  v1::ErrorDetail detail;
  detail.set_field(std::string(field));
  // An invalid name may be longer than a name can be, or not even text: cut on a code point.
  detail.set_frame(ValidUtf8(name, kMaxFrameNameBytes));
  return WithDetail(std::move(s), detail);
}

// ----------------------------------------------------------------------------- time

absl::StatusOr<TimeNs> FromProto(const google::protobuf::Timestamp& t, absl::string_view field) {
  if (t.nanos() < 0 || t.nanos() >= kNanosPerSecond) {
    return InvalidField(field, "",
                        absl::StrCat("nanos must be within [0, 999999999], got ", t.nanos()));
  }
  int64_t ns = 0;
  if (__builtin_mul_overflow(t.seconds(), kNanosPerSecond, &ns) ||
      __builtin_add_overflow(ns, static_cast<int64_t>(t.nanos()), &ns)) {
    return InvalidField(field, "",
                        absl::StrCat("seconds ", t.seconds(),
                                     " is outside the range of int64 nanoseconds "
                                     "(1677-09-21 to 2262-04-11)"));
  }
  return ns;
}

google::protobuf::Timestamp ToTimestamp(TimeNs t) {
  google::protobuf::Timestamp out;
  int64_t seconds = t / kNanosPerSecond;
  int64_t nanos = t % kNanosPerSecond;
  if (nanos < 0) {  // floor division: nanos is never negative
    nanos += kNanosPerSecond;
    seconds -= 1;
  }
  out.set_seconds(seconds);
  out.set_nanos(static_cast<int32_t>(nanos));
  return out;
}

absl::StatusOr<TimeNs> FromProto(const google::protobuf::Duration& d, absl::string_view field) {
  if (d.seconds() < 0 || d.nanos() < 0) {
    return InvalidField(field, "", "must not be negative");
  }
  if (d.nanos() >= kNanosPerSecond) {
    return InvalidField(field, "",
                        absl::StrCat("nanos must be within [0, 999999999], got ", d.nanos()));
  }
  int64_t ns = 0;
  if (__builtin_mul_overflow(d.seconds(), kNanosPerSecond, &ns) ||
      __builtin_add_overflow(ns, static_cast<int64_t>(d.nanos()), &ns)) {
    return InvalidField(field, "", "is longer than int64 nanoseconds can hold (292 years)");
  }
  return ns;
}

google::protobuf::Duration ToDuration(TimeNs d) {
  google::protobuf::Duration out;
  out.set_seconds(d / kNanosPerSecond);
  out.set_nanos(static_cast<int32_t>(d % kNanosPerSecond));
  return out;
}

// ----------------------------------------------------------------------------- geometry

absl::StatusOr<Vector3> FromProto(const v1::Vector3& v, absl::string_view field) {
  if (!AllFinite({v.x(), v.y(), v.z()})) {
    return InvalidField(field, "",
                        absl::StrCat("not finite (", v.x(), ", ", v.y(), ", ", v.z(), ")"));
  }
  return Vector3(v.x(), v.y(), v.z());
}

absl::StatusOr<Quaternion> RotationFromProto(const v1::Quaternion& q, absl::string_view field) {
  if (!AllFinite({q.w(), q.x(), q.y(), q.z()})) {
    return InvalidField(field, "", "has a NaN or infinite component");
  }
  if (q.w() == 0 && q.x() == 0 && q.y() == 0 && q.z() == 0) {
    return InvalidField(field, "", "is all zeros (unset); the identity rotation is w=1, x=y=z=0");
  }
  const double norm = std::sqrt(q.w() * q.w() + q.x() * q.x() + q.y() * q.y() + q.z() * q.z());
  if (std::abs(norm - 1.0) > RigidTransform::kUnitNormTolerance) {
    return InvalidField(field, "",
                        absl::StrCat("is not a unit quaternion: |q| = ", norm, ", allowed 1 ± ",
                                     RigidTransform::kUnitNormTolerance));
  }
  return Quaternion(q.w() / norm, q.x() / norm, q.y() / norm, q.z() / norm);
}

absl::StatusOr<RigidTransform> FromProto(const v1::TransformInput& in, absl::string_view field) {
  switch (in.form_case()) {
    case v1::TransformInput::kRotationTranslation: {
      // Field names are built only for an error (a batch converts thousands of valid poses):
      // a failed check is repeated with its field's name.
      auto base = [field](absl::string_view leaf) {
        return absl::StrCat(field, ".rotation_translation", leaf);
      };
      const v1::RotationTranslation& rt = in.rotation_translation();
      if (!rt.has_rotation()) {
        return InvalidField(base(".rotation"), "", "unset; the identity rotation is w=1, x=y=z=0");
      }
      absl::StatusOr<Quaternion> r = RotationFromProto(rt.rotation(), "");
      if (!r.ok()) return RotationFromProto(rt.rotation(), base(".rotation")).status();
      absl::StatusOr<Vector3> t = FromProto(rt.translation(), "");
      if (!t.ok()) return FromProto(rt.translation(), base(".translation")).status();
      return RigidTransform::FromUnitRotationTranslation(*r, *t);
    }
    case v1::TransformInput::kDualQuaternion: {
      auto base = [field](absl::string_view leaf = "") {
        return absl::StrCat(field, ".dual_quaternion", leaf);
      };
      const v1::Quaternion& r = in.dual_quaternion().real();
      const v1::Quaternion& d = in.dual_quaternion().dual();
      if (!AllFinite({r.w(), r.x(), r.y(), r.z(), d.w(), d.x(), d.y(), d.z()})) {
        return InvalidField(base(), "", "has a NaN or infinite component");
      }
      if (r.w() == 0 && r.x() == 0 && r.y() == 0 && r.z() == 0) {
        return InvalidField(base(".real"), "",
                            "is all zeros (unset); the identity is real w=1, dual 0");
      }
      absl::StatusOr<RigidTransform> X = RigidTransform::FromDualQuaternion(DualQuaternion(
          Quaternion(r.w(), r.x(), r.y(), r.z()), Quaternion(d.w(), d.x(), d.y(), d.z())));
      if (!X.ok()) return InvalidField(base(), "", X.status().message());
      return X;
    }
    case v1::TransformInput::FORM_NOT_SET:
      break;
  }
  return InvalidField(field, "", "unset: give rotation_translation or dual_quaternion");
}

void ToProto(const Vector3& v, v1::Vector3* out) {
  out->set_x(v.x);
  out->set_y(v.y);
  out->set_z(v.z);
}

void ToProto(const Quaternion& q, v1::Quaternion* out) {
  out->set_w(q.w());
  out->set_x(q.x());
  out->set_y(q.y());
  out->set_z(q.z());
}

void ToProto(const RigidTransform& X, v1::Transform* out) {
  const RigidTransform canonical = X.Canonicalized();
  const DualQuaternion& q = canonical.dual_quaternion();
  ToProto(q.real(), out->mutable_dual_quaternion()->mutable_real());
  ToProto(q.dual(), out->mutable_dual_quaternion()->mutable_dual());
  ToProto(q.real(), out->mutable_rotation());
  ToProto(canonical.translation(), out->mutable_translation());
}

// ----------------------------------------------------------------------------- writes

namespace {

// `op_field` names the operation ("operations[3]"); the upsert's field names are built from it
// only for an error.
absl::StatusOr<PutFrame> UpsertFromProto(const v1::UpsertFrame& in, absl::string_view op_field,
                                         UnsetFields* unset) {
  auto F = [op_field](absl::string_view leaf = "") {
    return absl::StrCat(op_field, ".upsert", leaf);
  };
  PutFrame out;
  out.name = in.name();
  if (!ValidateFrameName(in.name(), "").ok()) {
    FRAMETREE_RETURN_IF_ERROR(CheckFrameName(in.name(), F(".name")));
  }
  if (!in.parent().empty() && !ValidateFrameName(in.parent(), "").ok()) {
    FRAMETREE_RETURN_IF_ERROR(InFrame(CheckFrameName(in.parent(), F(".parent")), in.name()));
  }
  out.parent = in.parent();  // unset: "" until resolved against the stored frame
  const bool has_pose = in.has_pose();
  const bool has_samples = in.samples_size() > 0;
  const bool dynamic_settings =
      in.has_time_to_live() || in.has_history_window() || in.has_max_samples();
  if (unset != nullptr) {
    unset->parent = !in.has_parent();
    unset->kind = false;
  }
  switch (in.kind()) {
    case v1::FRAME_KIND_STATIC:
      out.kind = FrameKind::kStatic;
      break;
    case v1::FRAME_KIND_DYNAMIC:
      out.kind = FrameKind::kDynamic;
      break;
    case v1::FRAME_KIND_UNSPECIFIED:
      if (has_pose && has_samples) {
        return InvalidField(F(".kind"), in.name(),
                            "unspecified with both pose (static) and samples (dynamic): set kind");
      }
      if (!has_pose && !has_samples) {
        // Neither implies a kind: the stored one (a new frame: static, unless it sets dynamic
        // settings).
        if (unset != nullptr) unset->kind = true;
        out.kind = dynamic_settings ? FrameKind::kDynamic : FrameKind::kStatic;
        break;
      }
      out.kind = has_pose ? FrameKind::kStatic : FrameKind::kDynamic;
      break;
    default:
      return InvalidField(F(".kind"), in.name(),
                          absl::StrCat("unknown FrameKind value ", static_cast<int>(in.kind())));
  }
  if (out.kind == FrameKind::kStatic) {
    if (has_samples) {
      return InvalidField(F(".samples"), in.name(), "a static frame takes `pose`, not samples");
    }
    if (dynamic_settings && (unset == nullptr || !unset->kind)) {
      return InvalidField(F(), in.name(),
                          "time_to_live, history_window and max_samples apply to dynamic frames");
    }
    // Without a pose the frame keeps its stored one (a new root: the identity; the tree
    // refuses a new static child without one, naming operations[i].upsert.pose).
    if (!has_pose) return out;
    absl::StatusOr<RigidTransform> X_PC = FromProto(in.pose(), "");
    if (!X_PC.ok()) X_PC = FromProto(in.pose(), F(".pose"));
    if (!X_PC.ok()) return InFrame(X_PC.status(), in.name());
    out.poses.push_back(PoseInput{std::nullopt, *X_PC});
    return out;
  }
  if (has_pose) {
    return InvalidField(F(".pose"), in.name(),
                        "a dynamic frame takes stamped `samples`, not `pose`");
  }
  out.poses.reserve(in.samples_size());
  for (int i = 0; i < in.samples_size(); ++i) {
    auto sample_field = [&F, i](absl::string_view leaf) {
      return absl::StrCat(F(".samples["), i, "]", leaf);
    };
    const v1::Sample& sample = in.samples(i);
    PoseInput pose;
    if (sample.has_stamp()) {
      absl::StatusOr<TimeNs> stamp = FromProto(sample.stamp(), "");
      if (!stamp.ok()) stamp = FromProto(sample.stamp(), sample_field(".stamp"));
      if (!stamp.ok()) return InFrame(stamp.status(), in.name());
      pose.stamp_ns = *stamp;
    }
    absl::StatusOr<RigidTransform> X_PC = FromProto(sample.pose(), "");
    if (!X_PC.ok()) X_PC = FromProto(sample.pose(), sample_field(".pose"));
    if (!X_PC.ok()) return InFrame(X_PC.status(), in.name());
    pose.X_PC = *X_PC;
    out.poses.push_back(pose);
  }
  if (in.has_time_to_live()) {
    absl::StatusOr<TimeNs> ttl = FromProto(in.time_to_live(), F(".time_to_live"));
    if (!ttl.ok()) return InFrame(ttl.status(), in.name());
    out.ttl_ns = *ttl;
  }
  if (in.has_max_samples() && in.max_samples() < 1) {
    return InvalidField(
        F(".max_samples"), in.name(),
        absl::StrCat("must be >= 1 (unset keeps the current value), got ", in.max_samples()));
  }
  if (in.has_history_window() || in.has_max_samples()) {
    HistoryLimits limits;  // the unset one of the two takes the tree's default
    if (in.has_history_window()) {
      absl::StatusOr<TimeNs> window = FromProto(in.history_window(), F(".history_window"));
      if (!window.ok()) return InFrame(window.status(), in.name());
      if (*window <= 0) {
        return InvalidField(F(".history_window"), in.name(), "must be > 0");
      }
      limits.window_ns = *window;
    }
    if (in.has_max_samples()) limits.max_samples = in.max_samples();
    out.history = limits;
  }
  return out;
}

absl::StatusOr<MoveFrame> MoveFromProto(const v1::MoveFrame& in, const std::string& field) {
  MoveFrame out;
  out.name = in.name();
  FRAMETREE_RETURN_IF_ERROR(CheckFrameName(in.name(), absl::StrCat(field, ".name")));
  switch (in.expressed_in()) {
    case v1::MoveFrame::EXPRESSED_IN_PARENT:
      out.side = MoveFrame::Side::kInParent;
      break;
    case v1::MoveFrame::EXPRESSED_IN_FRAME:
      out.side = MoveFrame::Side::kInFrame;
      break;
    case v1::MoveFrame::EXPRESSED_UNSPECIFIED:
      return InvalidField(absl::StrCat(field, ".expressed_in"), in.name(),
                          "unspecified: EXPRESSED_IN_PARENT (X_PC <- delta * X_PC) or "
                          "EXPRESSED_IN_FRAME (X_PC <- X_PC * delta)");
    default:
      return InvalidField(absl::StrCat(field, ".expressed_in"), in.name(),
                          absl::StrCat("unknown value ", static_cast<int>(in.expressed_in())));
  }
  absl::StatusOr<RigidTransform> delta = FromProto(in.delta(), absl::StrCat(field, ".delta"));
  if (!delta.ok()) return InFrame(delta.status(), in.name());
  out.delta = *delta;
  if (in.has_stamp()) {
    absl::StatusOr<TimeNs> stamp = FromProto(in.stamp(), absl::StrCat(field, ".stamp"));
    if (!stamp.ok()) return InFrame(stamp.status(), in.name());
    out.stamp_ns = *stamp;
  }
  return out;
}

absl::Status CheckAuthority(absl::string_view authority, absl::string_view field) {
  if (authority.size() > kMaxAuthorityBytes) {
    return InvalidField(field, "", absl::StrCat("longer than ", kMaxAuthorityBytes, " bytes"));
  }
  return absl::OkStatus();
}

// The fields PutFramesRequest and DeleteFramesRequest share: authority and compare-and-set.
template <typename Request>
absl::StatusOr<WriteBatch> BatchHeader(const Request& request) {
  FRAMETREE_RETURN_IF_ERROR(CheckAuthority(request.authority(), "authority"));
  WriteBatch batch;
  batch.authority = request.authority();
  if (request.has_expected_revision()) {
    FRAMETREE_RETURN_IF_ERROR(
        CheckRevision(request.expected_revision().value(), "expected_revision"));
    batch.expected_revision = request.expected_revision().value();
  }
  return batch;
}

}  // namespace

absl::StatusOr<WriteBatch> FromProto(const v1::PutFramesRequest& request,
                                     const RequestLimits& limits, std::vector<UnsetFields>* unset) {
  if (request.operations_size() == 0) {
    return InvalidField("operations", "", "empty batch: nothing to write");
  }
  if (request.operations_size() > limits.max_batch_operations) {
    return TooManyEntries("operations", request.operations_size(), limits.max_batch_operations);
  }
  FRAMETREE_ASSIGN_OR_RETURN(WriteBatch batch, BatchHeader(request));
  // A frame may be upserted or deleted once per batch (two would be ambiguous); moves compose
  // in order, on the value left by the operations before them.
  // Views of the request's names; the field name is built only for an error.
  std::set<absl::string_view> written;
  auto once = [&written](absl::string_view name, const std::string& op_field,
                         absl::string_view leaf) -> absl::Status {
    if (!written.insert(name).second) {
      return InvalidField(absl::StrCat(op_field, leaf), name,
                          "the same frame is upserted or deleted twice in one batch");
    }
    return absl::OkStatus();
  };
  batch.ops.reserve(request.operations_size());
  for (int i = 0; i < request.operations_size(); ++i) {
    const v1::FrameOperation& op = request.operations(i);
    const std::string field = absl::StrCat("operations[", i, "]");
    switch (op.op_case()) {
      case v1::FrameOperation::kUpsert: {
        if (op.upsert().samples_size() > limits.max_samples_per_frame_op) {
          return TooManyEntries(absl::StrCat(field, ".upsert.samples"), op.upsert().samples_size(),
                                limits.max_samples_per_frame_op);
        }
        UnsetFields fields;
        fields.op = batch.ops.size();
        FRAMETREE_ASSIGN_OR_RETURN(PutFrame put, UpsertFromProto(op.upsert(), field, &fields));
        if (put.history.has_value()) {
          fields.history_window = !op.upsert().has_history_window();
          fields.max_samples = !op.upsert().has_max_samples();
        }
        if (unset != nullptr &&
            (fields.parent || fields.kind || fields.history_window || fields.max_samples)) {
          unset->push_back(fields);
        }
        FRAMETREE_RETURN_IF_ERROR(once(op.upsert().name(), field, ".upsert.name"));
        batch.ops.push_back(std::move(put));
        break;
      }
      case v1::FrameOperation::kMove: {
        FRAMETREE_ASSIGN_OR_RETURN(MoveFrame move,
                                   MoveFromProto(op.move(), absl::StrCat(field, ".move")));
        batch.ops.push_back(std::move(move));
        break;
      }
      case v1::FrameOperation::kDelete: {
        const std::string name_field = absl::StrCat(field, ".delete.name");
        FRAMETREE_RETURN_IF_ERROR(CheckFrameName(op.delete_().name(), name_field));
        FRAMETREE_RETURN_IF_ERROR(once(op.delete_().name(), field, ".delete.name"));
        batch.ops.push_back(DeleteFrame{op.delete_().name(), op.delete_().recursive()});
        break;
      }
      case v1::FrameOperation::OP_NOT_SET:
        return InvalidField(field, "", "no operation set: give upsert, move or delete");
    }
  }
  return batch;
}

absl::StatusOr<WriteBatch> FromProto(const v1::DeleteFramesRequest& request,
                                     const RequestLimits& limits,
                                     std::vector<UnsetFields>* /*unset: deletes have none*/) {
  if (request.names_size() == 0) return InvalidField("names", "", "empty: nothing to delete");
  if (request.names_size() > limits.max_batch_operations) {
    return TooManyEntries("names", request.names_size(), limits.max_batch_operations);
  }
  FRAMETREE_ASSIGN_OR_RETURN(WriteBatch batch, BatchHeader(request));
  std::set<std::string, std::less<>> seen;
  for (int i = 0; i < request.names_size(); ++i) {
    const std::string field = absl::StrCat("names[", i, "]");
    FRAMETREE_RETURN_IF_ERROR(CheckFrameName(request.names(i), field));
    if (!seen.insert(request.names(i)).second) {
      return InvalidField(field, request.names(i), "named twice");
    }
    batch.ops.push_back(DeleteFrame{request.names(i), request.recursive()});
  }
  return batch;
}

void ResolveUnset(const Snapshot& base, const HistoryLimits& defaults,
                  const std::vector<UnsetFields>& unset, WriteBatch& batch) {
  for (const UnsetFields& u : unset) {
    auto* put = std::get_if<PutFrame>(&batch.ops[u.op]);
    if (put == nullptr) continue;
    absl::StatusOr<FrameRecord> stored = base.GetFrame(put->name, /*with_samples=*/false);
    if (u.parent) put->parent = stored.ok() ? stored->parent : "";
    if (u.kind && stored.ok()) put->kind = stored->kind;
    if (put->history.has_value()) {
      const HistoryLimits& keep = stored.ok() ? stored->history : defaults;
      if (u.history_window) put->history->window_ns = keep.window_ns;
      if (u.max_samples) put->history->max_samples = keep.max_samples;
    }
  }
}

// ----------------------------------------------------------------------------- reads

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
  if (const ErrorDetail* range = absl::IsOutOfRange(result.status()) ? &core_detail : nullptr) {
    if (!range->edges.empty()) {
      detail.set_edge(range->edges.front());
      detail.set_frame(range->edges.front());
      absl::StatusOr<FrameRecord> edge = snapshot.GetFrame(range->edges.front(), true);
      if (edge.ok() && !edge->samples.empty()) {
        *detail.mutable_available_from() = ToTimestamp(edge->samples.front().stamp_ns);
        *detail.mutable_available_until() = ToTimestamp(edge->samples.back().stamp_ns);
      }
    }
    if (range->time_ns) *detail.mutable_requested_time() = ToTimestamp(*range->time_ns);
    // The time asked (TIME_MODE_AT), or the mode that chose one.
    detail.set_field(field_of(spec.time.mode == LookupTime::Mode::kAt ? "time" : "mode"));
  }
  return WithDetail(result.status(), detail);
}

void ToProto(const LookupResult& result, v1::LookupResponse* out) {
  ToProto(result.X_TS, out->mutable_transform());
  if (result.time_ns) *out->mutable_time_used() = ToTimestamp(*result.time_ns);
  out->set_revision(result.revision);
  for (const std::string& frame : result.path) out->add_path(frame);
}

void SortParentsFirst(std::vector<FrameRecord>& frames) {
  std::stable_sort(frames.begin(), frames.end(),
                   [](const FrameRecord& a, const FrameRecord& b) { return a.depth < b.depth; });
}

void ToProto(const FrameRecord& record, v1::Frame* out) {
  out->set_name(record.name);
  out->set_parent(record.parent);
  out->set_kind(record.kind == FrameKind::kStatic ? v1::FRAME_KIND_STATIC : v1::FRAME_KIND_DYNAMIC);
  if (!record.samples.empty()) ToProto(record.samples.back().X_PC, out->mutable_pose());
  if (record.kind == FrameKind::kDynamic) {
    if (!record.samples.empty()) {
      *out->mutable_oldest_stamp() = ToTimestamp(record.samples.front().stamp_ns);
      *out->mutable_newest_stamp() = ToTimestamp(record.samples.back().stamp_ns);
    }
    out->set_sample_count(static_cast<int64_t>(record.samples.size()));
    if (record.ttl_ns && *record.ttl_ns > 0) {
      *out->mutable_time_to_live() = ToDuration(*record.ttl_ns);
    }
    *out->mutable_history_window() = ToDuration(record.history.window_ns);
    out->set_max_samples(record.history.max_samples);
  }
  out->set_authority(record.authority);
  out->set_modified_revision(record.modified_revision);
  out->set_depth(record.depth);
  out->set_child_count(record.child_count);
}

namespace {

v1::FrameChange::Kind ChangeKindToProto(ChangeKind kind) {
  switch (kind) {
    case ChangeKind::kCreated:
      return v1::FrameChange::KIND_CREATED;
    case ChangeKind::kUpdated:
      return v1::FrameChange::KIND_UPDATED;
    case ChangeKind::kReparented:
      return v1::FrameChange::KIND_REPARENTED;
    case ChangeKind::kRetyped:
      return v1::FrameChange::KIND_RETYPED;
    case ChangeKind::kDeleted:
      return v1::FrameChange::KIND_DELETED;
    case ChangeKind::kExpired:
      return v1::FrameChange::KIND_EXPIRED;
  }
  return v1::FrameChange::KIND_UNSPECIFIED;
}

}  // namespace

void ToProto(const ChangeEvent& event, const Snapshot* after, v1::WatchTreeEvent* out) {
  out->set_revision(event.revision);
  *out->mutable_commit_time() = ToTimestamp(event.commit_time_ns);
  out->set_authority(event.authority);
  for (const FrameChange& change : event.changes) {
    v1::FrameChange* c = out->add_changes();
    c->set_kind(ChangeKindToProto(change.kind));
    absl::StatusOr<FrameRecord> record = after != nullptr && change.kind != ChangeKind::kDeleted &&
                                                 change.kind != ChangeKind::kExpired
                                             ? after->GetFrame(change.frame, true)
                                             : absl::NotFoundError("deleted");
    if (record.ok()) {
      ToProto(*record, c->mutable_frame());
    } else {
      c->mutable_frame()->set_name(change.frame);
      c->mutable_frame()->set_parent(change.parent);
    }
    // The samples this event wrote for the frame, with the stamps they were stored at.
    for (const FrameOp& op : event.batch.ops) {
      const auto* put = std::get_if<PutFrame>(&op);
      if (put == nullptr || put->name != change.frame || put->kind != FrameKind::kDynamic) continue;
      for (const PoseInput& pose : put->poses) {
        v1::Sample* sample = c->add_samples();
        if (pose.stamp_ns) *sample->mutable_stamp() = ToTimestamp(*pose.stamp_ns);
        const RigidTransform canonical = pose.X_PC.Canonicalized();
        auto* rt = sample->mutable_pose()->mutable_rotation_translation();
        ToProto(canonical.rotation(), rt->mutable_rotation());
        ToProto(canonical.translation(), rt->mutable_translation());
      }
    }
  }
}

}  // namespace frametree::server
