#include "server/write_errors.h"

#include <cstddef>
#include <optional>
#include <string>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "server/errors.h"

namespace frametree::server {
namespace {

// What the core's "ops[N]..." prefix of a message says.
struct CoreField {
  size_t op = 0;
  int pose = -1;           // ".poses[M]"
  absl::string_view leaf;  // ".name", ".parent", ".pose" or ""
  absl::string_view rest;  // the message after the prefix
};

bool ParseIndex(absl::string_view* s, absl::string_view open, size_t* index) {
  if (!absl::ConsumePrefix(s, open)) return false;
  const size_t close = s->find(']');
  if (close == absl::string_view::npos || !absl::SimpleAtoi(s->substr(0, close), index)) {
    return false;
  }
  s->remove_prefix(close + 1);
  return true;
}

std::optional<CoreField> ParseCoreField(absl::string_view message) {
  CoreField f;
  if (!ParseIndex(&message, "ops[", &f.op)) return std::nullopt;
  size_t pose = 0;
  if (ParseIndex(&message, ".poses[", &pose)) f.pose = static_cast<int>(pose);
  for (absl::string_view leaf : {".name", ".parent", ".pose"}) {
    if (absl::ConsumePrefix(&message, leaf)) f.leaf = leaf;
  }
  f.rest = message;
  return f;
}

// Drops " (e.g. 'child')" from a message when the caller may not read that frame.
std::string Redacted(std::string message, const MayRead& may_read) {
  static constexpr char kExample[] = " (e.g. '";
  const size_t at = message.find(kExample);
  if (at == std::string::npos || !may_read) return message;
  const size_t begin = at + sizeof(kExample) - 1;
  const size_t end = message.find("')", begin);
  if (end == std::string::npos) return message;
  if (may_read(absl::string_view(message).substr(begin, end - begin))) return message;
  message.erase(at, end + 2 - at);
  return message;
}

struct WireOp {
  std::string field;  // "operations[3].upsert"
  std::string frame;
  std::string parent;
  bool dynamic = false;
  bool is_delete = false;
  bool is_upsert = false;
};

absl::Status Rewrite(const absl::Status& status, const WireOp* op, const CoreField* core,
                     const MayRead& may_read) {
  v1::ErrorDetail detail = DetailOf(status);
  std::string message = std::string(status.message());
  if (op != nullptr && core != nullptr) {
    std::string field = op->field;
    // An upsert's only FAILED_PRECONDITIONs are about its parent (a cycle, itself).
    const absl::string_view leaf = core->leaf.empty() && op->is_upsert &&
                                           status.code() == absl::StatusCode::kFailedPrecondition
                                       ? absl::string_view(".parent")
                                       : core->leaf;
    if (core->pose >= 0) {
      absl::StrAppend(&field, op->dynamic ? absl::StrCat(".samples[", core->pose, "]") : ".pose");
    }
    if (!leaf.empty() && !absl::StartsWith(op->field, "names[")) {
      absl::StrAppend(&field, leaf);
    } else if (leaf.empty() && core->pose < 0 && op->is_delete &&
               !absl::StartsWith(op->field, "names[")) {
      absl::StrAppend(&field, ".name");
    }
    message = absl::StrCat(field, core->rest);
    if (detail.field().empty()) detail.set_field(field);
    if (detail.frame().empty()) {
      const bool missing_parent = leaf == ".parent" && status.code() == absl::StatusCode::kNotFound;
      detail.set_frame(missing_parent ? op->parent : op->frame);
    }
  }
  if (status.code() == absl::StatusCode::kAborted && detail.field().empty()) {
    detail.set_field("expected_revision");
  }
  message = Redacted(std::move(message), may_read);
  absl::Status out(status.code(), message);
  v1::ErrorDetail payload = detail;
  payload.clear_code();
  payload.clear_message();
  return WithDetail(std::move(out), payload);
}

}  // namespace

absl::Status WireWriteError(const absl::Status& status, const v1::PutFramesRequest& request,
                            const MayRead& may_read) {
  if (status.ok()) return status;
  std::optional<CoreField> core = ParseCoreField(status.message());
  std::optional<WireOp> op;
  if (core && core->op < static_cast<size_t>(request.operations_size())) {
    const v1::FrameOperation& in = request.operations(static_cast<int>(core->op));
    op.emplace();
    const std::string base = absl::StrCat("operations[", core->op, "]");
    switch (in.op_case()) {
      case v1::FrameOperation::kUpsert:
        op->field = absl::StrCat(base, ".upsert");
        op->is_upsert = true;
        op->frame = in.upsert().name();
        op->parent = in.upsert().parent();
        op->dynamic =
            in.upsert().samples_size() > 0 || in.upsert().kind() == v1::FRAME_KIND_DYNAMIC;
        break;
      case v1::FrameOperation::kMove:
        op->field = absl::StrCat(base, ".move");
        op->frame = in.move().name();
        break;
      case v1::FrameOperation::kDelete:
        op->field = absl::StrCat(base, ".delete");
        op->frame = in.delete_().name();
        op->is_delete = true;
        break;
      case v1::FrameOperation::OP_NOT_SET:
        op.reset();
        break;
    }
  }
  return Rewrite(status, op ? &*op : nullptr, core ? &*core : nullptr, may_read);
}

absl::Status WireWriteError(const absl::Status& status, const v1::DeleteFramesRequest& request,
                            const MayRead& may_read) {
  if (status.ok()) return status;
  std::optional<CoreField> core = ParseCoreField(status.message());
  std::optional<WireOp> op;
  if (core && core->op < static_cast<size_t>(request.names_size())) {
    op.emplace();
    op->field = absl::StrCat("names[", core->op, "]");
    op->frame = request.names(static_cast<int>(core->op));
    op->is_delete = true;
  }
  return Rewrite(status, op ? &*op : nullptr, core ? &*core : nullptr, may_read);
}

}  // namespace frametree::server
