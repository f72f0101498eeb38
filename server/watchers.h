// The watch streams: WatchTree (the committed change events under a root, filtered by the
// caller's prefixes) and WatchTransform (X_TS each time its path changes, with deadband and
// minimum interval). Each stream is a reactor registered with the WatchHub, which pokes it
// after every commit; it then pulls what it has not sent from the tree, one write at a time.
#ifndef FRAMETREE_SERVER_WATCHERS_H_
#define FRAMETREE_SERVER_WATCHERS_H_

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <map>
#include <memory>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "frametree/core/frame_tree.h"
#include "frametree/v1/frametree.pb.h"
#include "server/auth.h"
#include "server/service.h"
#include "server/watch_hub.h"

namespace frametree::server {

// The lookups of the WatchTransform streams at the newest revision, one per distinct request:
// streams watching the same pair share, per commit, one path signature, one lookup and one
// serialized event (written as the same bytes to every stream).
class SharedLookups {
 public:
  class Entry;
  // The entry of `key` (a serialized LookupRequest of `target` and `source`) at `snapshot`,
  // made by the first caller for that revision.
  std::shared_ptr<const Entry> Get(const Snapshot& snapshot, const std::string& key,
                                   absl::string_view target, absl::string_view source);

 private:
  absl::Mutex mu_;
  int64_t revision_ ABSL_GUARDED_BY(mu_) = -1;
  std::map<std::string, std::shared_ptr<const Entry>> entries_ ABSL_GUARDED_BY(mu_);
};

// The reactor of a WatchTree call. With `caller` an error (not authorized), or a request that
// is not valid, the stream ends at once with that error.
grpc::ServerWriteReactor<v1::WatchTreeEvent>* StartTreeWatch(
    FrameTreeService* service, FrameTree* tree, WatchHub* hub,
    const grpc::CallbackServerContext& context, const v1::WatchTreeRequest& request,
    const absl::StatusOr<Caller>& caller);
// The reactor of a WatchTransform call (registered raw: it writes serialized events).
grpc::ServerWriteReactor<grpc::ByteBuffer>* StartTransformWatch(
    FrameTreeService* service, FrameTree* tree, WatchHub* hub, SharedLookups* lookups,
    const grpc::CallbackServerContext& context, const v1::WatchTransformRequest& request,
    const absl::StatusOr<Caller>& caller);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_WATCHERS_H_
