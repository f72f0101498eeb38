#include "server/request_auth.h"

#include <algorithm>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "frametree/core/status_macros.h"
#include "server/errors.h"

namespace frametree::server {
namespace {

constexpr absl::string_view kOutsidePrefixes = "(a frame outside the caller's prefixes)";

}  // namespace

Role RequiredRole(Method method) {
  switch (method) {
    case Method::kPutFrames:
    case Method::kDeleteFrames:
      return Role::kWrite;
    case Method::kGetStats:
      return Role::kAdmin;
    case Method::kListFrames:
    case Method::kGetFrame:
    case Method::kLookup:
    case Method::kLookupBatch:
    case Method::kCompose:
    case Method::kApply:
    case Method::kWatchTree:
    case Method::kWatchTransform:
    case Method::kCount:
      break;
  }
  return Role::kRead;
}

absl::StatusOr<Caller> AuthorizeMethod(const Authorizer* auth,
                                       const grpc::CallbackServerContext& context, Method method) {
  if (auth == nullptr) return Caller();
  FRAMETREE_ASSIGN_OR_RETURN(Caller caller, auth->Authenticate(context));
  FRAMETREE_RETURN_IF_ERROR(caller.Require(RequiredRole(method), MethodName(method)));
  return caller;
}

absl::Status CheckWrites(const Caller& caller, const WriteBatch& batch, bool delete_request) {
  if (!caller.authenticated()) return absl::OkStatus();
  for (size_t i = 0; i < batch.ops.size(); ++i) {
    const FrameOp& op = batch.ops[i];
    if (delete_request) {
      FRAMETREE_RETURN_IF_ERROR(
          caller.CheckWrite(std::get<DeleteFrame>(op).name, absl::StrCat("names[", i, "]")));
    } else if (const auto* put = std::get_if<PutFrame>(&op)) {
      const std::string field = absl::StrCat("operations[", i, "].upsert");
      FRAMETREE_RETURN_IF_ERROR(caller.CheckWrite(put->name, absl::StrCat(field, ".name")));
      if (put->history.has_value()) {
        FRAMETREE_RETURN_IF_ERROR(caller.Require(
            Role::kAdmin, absl::StrCat("setting history limits (", field, ".history_window / ",
                                       field, ".max_samples) of frame '", put->name, "'")));
      }
    } else if (const auto* move = std::get_if<MoveFrame>(&op)) {
      FRAMETREE_RETURN_IF_ERROR(
          caller.CheckWrite(move->name, absl::StrCat("operations[", i, "].move.name")));
    } else {
      FRAMETREE_RETURN_IF_ERROR(caller.CheckWrite(std::get<DeleteFrame>(op).name,
                                                  absl::StrCat("operations[", i, "].delete.name")));
    }
  }
  return absl::OkStatus();
}

WritePath::Check SubtreeCheck(const Caller& caller, const WriteBatch& batch, bool delete_request) {
  if (!caller.authenticated()) return nullptr;
  std::vector<std::pair<std::string, std::string>> roots;  // (frame, its wire field)
  for (size_t i = 0; i < batch.ops.size(); ++i) {
    const auto* del = std::get_if<DeleteFrame>(&batch.ops[i]);
    if (del == nullptr || !del->recursive) continue;
    roots.emplace_back(del->name, delete_request ? absl::StrCat("names[", i, "]")
                                                 : absl::StrCat("operations[", i, "].delete.name"));
  }
  if (roots.empty()) return nullptr;
  return [caller, roots = std::move(roots)](const Snapshot& base, WriteBatch&) -> absl::Status {
    for (const auto& [root, field] : roots) {
      absl::StatusOr<std::vector<FrameRecord>> subtree = base.ListFrames(root);
      if (!subtree.ok()) continue;  // an unknown frame: the batch itself reports it
      for (const FrameRecord& frame : *subtree) {
        if (caller.MayWrite(frame.name)) continue;
        const std::string why = absl::StrCat("recursive delete of '", root, "'");
        if (caller.MayRead(frame.name)) return caller.CheckWrite(frame.name, why);
        // A frame the caller may not read is not named, not even by its existence.
        v1::ErrorDetail detail;
        detail.set_frame(root);
        detail.set_field(field);
        return WithDetail(absl::PermissionDeniedError(absl::StrCat(
                              field, ": '", caller.name(), "' may not delete the subtree of '",
                              root, "': it holds frames outside the credential's prefixes")),
                          detail);
      }
    }
    return absl::OkStatus();
  };
}

absl::Status CheckLookup(const Caller& caller, const v1::LookupRequest& lookup,
                         absl::string_view field) {
  if (!caller.authenticated()) return absl::OkStatus();
  const std::string prefix = field.empty() ? "" : absl::StrCat(field, ".");
  FRAMETREE_RETURN_IF_ERROR(
      caller.CheckRead(lookup.target_frame(), absl::StrCat(prefix, "target_frame")));
  FRAMETREE_RETURN_IF_ERROR(
      caller.CheckRead(lookup.source_frame(), absl::StrCat(prefix, "source_frame")));
  if (!lookup.fixed_frame().empty()) {
    FRAMETREE_RETURN_IF_ERROR(
        caller.CheckRead(lookup.fixed_frame(), absl::StrCat(prefix, "fixed_frame")));
  }
  return absl::OkStatus();
}

absl::Status CheckTerm(const Caller& caller, const v1::ComposeTerm& term, absl::string_view field) {
  if (term.term_case() != v1::ComposeTerm::kLookup) return absl::OkStatus();
  return CheckLookup(caller, term.lookup(), absl::StrCat(field, ".lookup"));
}

void RedactPath(const Caller& caller, v1::LookupResponse* response) {
  if (!caller.authenticated()) return;
  auto* path = response->mutable_path();
  path->erase(
      std::remove_if(path->begin(), path->end(),
                     [&caller](const std::string& frame) { return !caller.MayRead(frame); }),
      path->end());
}

absl::Status RedactError(const Caller& caller, const absl::Status& status) {
  if (status.ok() || !caller.authenticated()) return status;
  v1::ErrorDetail detail = DetailOf(status);
  const std::string message(status.message());
  std::string redacted;
  bool changed = false;
  // Names in messages are quoted: 'name'.
  for (size_t at = 0; at < message.size();) {
    const size_t open = message.find('\'', at);
    const size_t close = open == std::string::npos ? open : message.find('\'', open + 1);
    if (close == std::string::npos) {
      redacted.append(message, at, std::string::npos);
      break;
    }
    const absl::string_view name(message.data() + open + 1, close - open - 1);
    redacted.append(message, at, open - at);
    if (!name.empty() && !caller.MayRead(name)) {
      redacted.append(kOutsidePrefixes.data(), kOutsidePrefixes.size());
      changed = true;
    } else {
      redacted.append(message, open, close - open + 1);
    }
    at = close + 1;
  }
  for (std::string* name : {detail.mutable_frame(), detail.mutable_edge()}) {
    if (!name->empty() && !caller.MayRead(*name)) {
      name->clear();
      changed = true;
    }
  }
  if (!changed) return status;
  detail.set_message(redacted);
  absl::Status out(status.code(), redacted);
  out.SetPayload(kErrorDetailTypeUrl, absl::Cord(detail.SerializeAsString()));
  return out;
}

}  // namespace frametree::server
