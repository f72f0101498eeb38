#include "server/write_errors.h"

#include <cstddef>
#include <optional>
#include <string>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "server/errors.h"

namespace frametree::server {
namespace {

// The wire name of the part of an operation the core's error names.
absl::string_view PartName(ErrorDetail::Field part) {
  switch (part) {
    case ErrorDetail::Field::kName:
      return ".name";
    case ErrorDetail::Field::kParent:
      return ".parent";
    case ErrorDetail::Field::kPose:
      return ".pose";
    case ErrorDetail::Field::kNone:
      break;
  }
  return "";
}

struct WireOp {
  std::string field;  // "operations[3].upsert"
  bool dynamic = false;
  bool is_delete = false;
  bool is_upsert = false;
};

absl::Status Rewrite(const absl::Status& status, const ErrorDetail& core, const WireOp* op,
                     const MayRead& may_read) {
  v1::ErrorDetail detail = DetailOf(status);
  std::string message = std::string(status.message());
  if (op != nullptr) {
    std::string field = op->field;
    // An upsert's only FAILED_PRECONDITIONs are about its parent (a cycle, itself).
    const absl::string_view leaf = core.field == ErrorDetail::Field::kNone && op->is_upsert &&
                                           status.code() == absl::StatusCode::kFailedPrecondition
                                       ? absl::string_view(".parent")
                                       : PartName(core.field);
    if (core.pose.has_value()) {
      absl::StrAppend(&field, op->dynamic ? absl::StrCat(".samples[", *core.pose, "]") : ".pose");
    }
    if (!leaf.empty() && !absl::StartsWith(op->field, "names[")) {
      absl::StrAppend(&field, leaf);
    } else if (leaf.empty() && !core.pose.has_value() && op->is_delete &&
               !absl::StartsWith(op->field, "names[")) {
      absl::StrAppend(&field, ".name");
    }
    // A refused write never names a frame its caller may not read.
    const bool with_example =
        !may_read || core.example_frame.empty() || may_read(core.example_frame);
    message = absl::StrCat(field, core.Reason(with_example));
    if (detail.field().empty()) detail.set_field(field);
    if (detail.frame().empty()) detail.set_frame(core.frame);
  }
  if (status.code() == absl::StatusCode::kAborted && detail.field().empty()) {
    detail.set_field("expected_revision");
  }
  absl::Status out(status.code(), message);
  v1::ErrorDetail payload = detail;
  payload.clear_code();
  payload.clear_message();
  return WithDetail(std::move(out), payload);
}

}  // namespace

absl::Status WireWriteError(const absl::Status& status, const ErrorDetail& core,
                            const v1::PutFramesRequest& request, const MayRead& may_read) {
  if (status.ok()) return status;
  std::optional<WireOp> op;
  if (core.op && *core.op < static_cast<size_t>(request.operations_size())) {
    const v1::FrameOperation& in = request.operations(static_cast<int>(*core.op));
    op.emplace();
    const std::string base = absl::StrCat("operations[", *core.op, "]");
    switch (in.op_case()) {
      case v1::FrameOperation::kUpsert:
        op->field = absl::StrCat(base, ".upsert");
        op->is_upsert = true;
        op->dynamic =
            in.upsert().samples_size() > 0 || in.upsert().kind() == v1::FRAME_KIND_DYNAMIC;
        break;
      case v1::FrameOperation::kMove:
        op->field = absl::StrCat(base, ".move");
        break;
      case v1::FrameOperation::kDelete:
        op->field = absl::StrCat(base, ".delete");
        op->is_delete = true;
        break;
      case v1::FrameOperation::OP_NOT_SET:
        op.reset();
        break;
    }
  }
  return Rewrite(status, core, op ? &*op : nullptr, may_read);
}

absl::Status WireWriteError(const absl::Status& status, const ErrorDetail& core,
                            const v1::DeleteFramesRequest& request, const MayRead& may_read) {
  if (status.ok()) return status;
  std::optional<WireOp> op;
  if (core.op && *core.op < static_cast<size_t>(request.names_size())) {
    op.emplace();
    op->field = absl::StrCat("names[", *core.op, "]");
    op->is_delete = true;
  }
  return Rewrite(status, core, op ? &*op : nullptr, may_read);
}

}  // namespace frametree::server
