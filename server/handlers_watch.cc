// The watch handlers: WatchTree and WatchTransform start a stream (server/watchers.h).
#include <string>
#include <vector>

#include "server/errors.h"
#include "server/service.h"
#include "server/watchers.h"
#include "wire/metadata.h"

namespace frametree::server {

grpc::ServerWriteReactor<v1::WatchTreeEvent>* FrameTreeService::WatchTree(
    grpc::CallbackServerContext* context, const v1::WatchTreeRequest* request) {
  context->AddInitialMetadata(wire::kSnapshotPartsMetadata, "1");
  context->AddInitialMetadata(wire::kIncarnationMetadata, incarnation_);
  return StartTreeWatch(this, tree_.get(), hub_.get(), *context, *request,
                        Authorize(*context, Method::kWatchTree));
}

grpc::ServerWriteReactor<grpc::ByteBuffer>* FrameTreeService::WatchTransform(
    grpc::CallbackServerContext* context, const grpc::ByteBuffer* request_bytes) {
  absl::StatusOr<Caller> caller = Authorize(*context, Method::kWatchTransform);
  v1::WatchTransformRequest request;
  if (caller.ok()) {
    // The method is registered raw (server/watchers.h): the request is parsed here.
    std::vector<grpc::Slice> slices;
    std::string bytes;
    if (request_bytes->Dump(&slices).ok()) {
      for (const grpc::Slice& slice : slices) {
        bytes.append(reinterpret_cast<const char*>(slice.begin()), slice.size());
      }
    }
    if (!request.ParseFromString(bytes)) {
      caller = InvalidField("request", "", "is not a valid frametree.v1.WatchTransformRequest");
    }
  }
  return StartTransformWatch(this, tree_.get(), hub_.get(), shared_lookups_.get(), *context,
                             request, caller);
}

}  // namespace frametree::server
