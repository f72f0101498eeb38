// The write handlers: PutFrames and DeleteFrames. A batch is converted and checked here, then
// committed by the write path, which answers the call once it is durable.
#include <functional>
#include <memory>
#include <utility>
#include <vector>

#include "frametree/core/status_macros.h"
#include "server/errors.h"
#include "server/request_auth.h"
#include "server/service.h"
#include "server/write_errors.h"
#include "wire/time.h"
#include "wire/write_batch.h"

namespace frametree::server {

template <typename Request>
grpc::ServerUnaryReactor* FrameTreeService::SubmitWrite(
    grpc::CallbackServerContext* context, Method method, const Request& request,
    std::function<void(const ChangeEvent&)> answer) {
  absl::StatusOr<Caller> caller = Authorize(*context, method);
  if (!caller.ok()) return Finish(context, method, caller.status());
  std::vector<wire::UnsetFields> unset;
  absl::StatusOr<WriteBatch> batch = wire::FromProto(request, options_.limits, &unset);
  if (!batch.ok()) return Finish(context, method, batch.status());
  if (absl::Status s = CheckWrites(*caller, *batch, method == Method::kDeleteFrames); !s.ok()) {
    return Finish(context, method, s);
  }
  if (caller->authenticated()) batch->authority = caller->name();
  WritePath::Check check = SubtreeCheck(*caller, *batch, method == Method::kDeleteFrames);
  if (!unset.empty()) {
    // Unset fields keep the stored values of the revision the batch applies to.
    check = [subtree = std::move(check), unset = std::move(unset),
             defaults = tree_->options().default_history](const Snapshot& base,
                                                          WriteBatch& batch) -> absl::Status {
      if (subtree) FRAMETREE_RETURN_IF_ERROR(subtree(base, batch));
      wire::ResolveUnset(base, defaults, unset, batch);
      return absl::OkStatus();
    };
  }
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  // The tree's refusal as a struct, held by the answer until it runs.
  auto refused = std::make_shared<ErrorDetail>();
  ErrorDetail* refused_out = refused.get();
  writes_->Submit(
      *std::move(batch),
      [this, reactor, method, &request, caller = *caller, answer = std::move(answer),
       refused = std::move(refused)](auto event) {
        if (event.ok()) answer(**event);
        FinishWrite(
            reactor, method,
            WireWriteError(event.status(), *refused, request,
                           [&caller](absl::string_view frame) { return caller.MayRead(frame); }));
      },
      std::move(check), refused_out);
  return reactor;
}

grpc::ServerUnaryReactor* FrameTreeService::PutFrames(grpc::CallbackServerContext* context,
                                                      const v1::PutFramesRequest* request,
                                                      v1::PutFramesResponse* response) {
  return SubmitWrite(context, Method::kPutFrames, *request, [response](const ChangeEvent& event) {
    response->set_revision(event.revision);
    *response->mutable_commit_time() = wire::ToTimestamp(event.commit_time_ns);
  });
}

grpc::ServerUnaryReactor* FrameTreeService::DeleteFrames(grpc::CallbackServerContext* context,
                                                         const v1::DeleteFramesRequest* request,
                                                         v1::DeleteFramesResponse* response) {
  return SubmitWrite(context, Method::kDeleteFrames, *request,
                     [response](const ChangeEvent& event) {
                       response->set_revision(event.revision);
                       for (const FrameChange& change : event.changes) {
                         if (change.kind == ChangeKind::kDeleted) {
                           response->add_deleted(change.frame);
                         }
                       }
                     });
}

void FrameTreeService::FinishWrite(grpc::ServerUnaryReactor* reactor, Method method,
                                   const absl::Status& status) {
  Count(method, status.ok());
  if (status.ok()) {
    reactor->Finish(grpc::Status::OK);
    return;
  }
  v1::ErrorDetail detail;
  detail.set_revision(tree_->revision());
  reactor->Finish(ToGrpcStatus(WithDetail(status, detail)));
}

}  // namespace frametree::server
