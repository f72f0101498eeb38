#include "wire/write_batch.h"

#include <cstddef>
#include <functional>
#include <set>
#include <string>
#include <utility>
#include <variant>

#include "absl/strings/str_cat.h"
#include "frametree/core/frame_name.h"
#include "frametree/core/status_macros.h"
#include "wire/error_detail.h"
#include "wire/frame_record.h"
#include "wire/time.h"
#include "wire/transform.h"

namespace frametree::wire {
namespace {

constexpr size_t kMaxAuthorityBytes = 256;

// Adds the frame to an error of a nested conversion that did not know it.
absl::Status InFrame(absl::Status s, absl::string_view frame) {
  if (s.ok() || frame.empty()) return s;
  v1::ErrorDetail detail = DetailOf(s);
  if (!detail.frame().empty()) return s;
  detail.set_frame(std::string(frame));
  return WithDetail(absl::Status(s.code(), absl::StrCat("frame '", frame, "': ", s.message())),
                    detail);
}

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

absl::Status ToProto(const WriteBatch& batch, v1::PutFramesRequest* out) {
  for (const FrameOp& op : batch.ops) {
    v1::FrameOperation* o = out->add_operations();
    if (const auto* put = std::get_if<PutFrame>(&op)) {
      v1::UpsertFrame* u = o->mutable_upsert();
      u->set_name(put->name);
      u->set_parent(put->parent);
      u->set_kind(ToProto(put->kind));
      if (put->kind == FrameKind::kStatic) {
        if (put->poses.size() > 1) {
          return absl::InvalidArgumentError(
              absl::StrCat("frame '", put->name, "': a static frame takes exactly one pose"));
        }
        if (!put->poses.empty()) ToProto(put->poses[0].X_PC, u->mutable_pose());
      } else {
        for (const PoseInput& pose : put->poses) {
          v1::Sample* s = u->add_samples();
          if (pose.stamp_ns) *s->mutable_stamp() = ToTimestamp(*pose.stamp_ns);
          ToProto(pose.X_PC, s->mutable_pose());
        }
        if (put->ttl_ns) *u->mutable_time_to_live() = ToDuration(*put->ttl_ns);
        if (put->history) {
          *u->mutable_history_window() = ToDuration(put->history->window_ns);
          u->set_max_samples(put->history->max_samples);
        }
      }
    } else if (const auto* move = std::get_if<MoveFrame>(&op)) {
      v1::MoveFrame* m = o->mutable_move();
      m->set_name(move->name);
      ToProto(move->delta, m->mutable_delta());
      m->set_expressed_in(move->side == MoveFrame::Side::kInParent
                              ? v1::MoveFrame::EXPRESSED_IN_PARENT
                              : v1::MoveFrame::EXPRESSED_IN_FRAME);
      if (move->stamp_ns) *m->mutable_stamp() = ToTimestamp(*move->stamp_ns);
    } else {
      const auto& del = std::get<DeleteFrame>(op);
      o->mutable_delete_()->set_name(del.name);
      o->mutable_delete_()->set_recursive(del.recursive);
    }
  }
  if (batch.expected_revision) {
    out->mutable_expected_revision()->set_value(*batch.expected_revision);
  }
  out->set_authority(batch.authority);
  return absl::OkStatus();
}

}  // namespace frametree::wire
