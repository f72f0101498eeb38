// The frametree.v1.FrameTree service: thin handlers over the core's FrameTree (callback API).
// Each handler authorizes the call (server/request_auth.h), converts the request (wire/),
// calls the one function that does the work and finishes: reads in handlers_read.cc, writes in
// handlers_write.cc, watches in handlers_watch.cc (their streams in server/watchers.h).
// Writes are serialised through one write path; watches pull committed events from the core's
// change feed (and a snapshot a part at a time from a listing streams share), so a slow stream
// holds no buffer of its own: one that falls behind the retained revisions is ended with
// RESOURCE_EXHAUSTED.
#ifndef FRAMETREE_SERVER_SERVICE_H_
#define FRAMETREE_SERVER_SERVICE_H_

#include <grpcpp/grpcpp.h>

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <set>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/functional/function_ref.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "absl/time/time.h"
#include "frametree/core/frame_tree.h"
#include "frametree/v1/frametree.grpc.pb.h"
#include "server/arena_allocator.h"
#include "server/auth.h"
#include "server/method.h"
#include "server/revision_waiters.h"
#include "server/stats.h"
#include "server/write_path.h"
#include "store/store.h"
#include "wire/write_batch.h"

namespace frametree::server {

struct ServiceOptions {
  wire::RequestLimits limits;
  // Most frames the tree may hold; a batch that would exceed it fails with RESOURCE_EXHAUSTED.
  int max_frames = 1'000'000;
  // Most concurrent WatchTree + WatchTransform streams; more fail with RESOURCE_EXHAUSTED.
  int max_watchers = 1'000;
  // Threads that write a commit's events to the watch streams, each taking the streams of
  // whole connections (1: the committing thread alone).
  int watch_fanout_threads = 1;
  // How often frames whose time-to-live ran out are deleted (0: never, for tests).
  absl::Duration ttl_sweep_interval = absl::Milliseconds(100);
  // Who may call what (server/auth.h); nullptr: every caller may do everything.
  std::shared_ptr<const Authorizer> auth;
  // Replicated store: how long a read naming an at_revision this replica has not applied yet
  // waits for it (then OUT_OF_RANGE).
  absl::Duration replica_read_wait = absl::Seconds(2);
};

class ListingCache;
class SharedLookups;
class SharedMirrorEvents;
class WatchHub;

// WatchTransform is registered raw (its events are serialized once per commit and written as
// bytes to every stream); its wire format is the proto's, as for every other method.
class FrameTreeService final
    : public v1::FrameTree::WithRawCallbackMethod_WatchTransform<v1::FrameTree::CallbackService> {
 public:
  // Loads the store's last committed revision into a new tree. Fails if the store cannot be
  // read or its contents do not form a valid tree.
  static absl::StatusOr<std::unique_ptr<FrameTreeService>> Create(
      FrameTreeOptions tree_options, ServiceOptions options, std::unique_ptr<store::Store> store);
  ~FrameTreeService() override;

  // Ends every watch stream with UNAVAILABLE ("server shutting down") and answers every new
  // call UNAVAILABLE (with detail; nothing is run); returns once the watches' status has gone
  // out (OnDone ran) or `deadline` passed.
  void BeginShutdown(absl::Time deadline);
  // After the credentials were reloaded: ends every watch stream whose caller is no longer
  // known (UNAUTHENTICATED) or may no longer watch it (PERMISSION_DENIED); the others go on,
  // filtered by the caller's new prefixes.
  void RevalidateWatches();
  // Waits until every write submitted so far is answered (durable or failed).
  void FlushWrites() { writes_->Flush(); }
  const store::Store& store() const { return *store_; }

  FrameTree& tree() { return *tree_; }
  // The store's incarnation (GetStatsResponse.incarnation).
  const std::string& incarnation() const { return incarnation_; }

  grpc::ServerUnaryReactor* PutFrames(grpc::CallbackServerContext* context,
                                      const v1::PutFramesRequest* request,
                                      v1::PutFramesResponse* response) override;
  grpc::ServerUnaryReactor* DeleteFrames(grpc::CallbackServerContext* context,
                                         const v1::DeleteFramesRequest* request,
                                         v1::DeleteFramesResponse* response) override;
  grpc::ServerUnaryReactor* ListFrames(grpc::CallbackServerContext* context,
                                       const v1::ListFramesRequest* request,
                                       v1::ListFramesResponse* response) override;
  grpc::ServerUnaryReactor* GetFrame(grpc::CallbackServerContext* context,
                                     const v1::GetFrameRequest* request,
                                     v1::GetFrameResponse* response) override;
  grpc::ServerUnaryReactor* Lookup(grpc::CallbackServerContext* context,
                                   const v1::LookupRequest* request,
                                   v1::LookupResponse* response) override;
  grpc::ServerUnaryReactor* LookupBatch(grpc::CallbackServerContext* context,
                                        const v1::LookupBatchRequest* request,
                                        v1::LookupBatchResponse* response) override;
  grpc::ServerUnaryReactor* Compose(grpc::CallbackServerContext* context,
                                    const v1::ComposeRequest* request,
                                    v1::ComposeResponse* response) override;
  grpc::ServerUnaryReactor* Apply(grpc::CallbackServerContext* context,
                                  const v1::ApplyRequest* request,
                                  v1::ApplyResponse* response) override;
  grpc::ServerWriteReactor<v1::WatchTreeEvent>* WatchTree(
      grpc::CallbackServerContext* context, const v1::WatchTreeRequest* request) override;
  // Streams frametree.v1.WatchTransformEvent messages for a frametree.v1.WatchTransformRequest.
  grpc::ServerWriteReactor<grpc::ByteBuffer>* WatchTransform(
      grpc::CallbackServerContext* context, const grpc::ByteBuffer* request) override;
  grpc::ServerUnaryReactor* GetStats(grpc::CallbackServerContext* context,
                                     const v1::GetStatsRequest* request,
                                     v1::GetStatsResponse* response) override;

  // The service's clock (the tree's, when it has one): the listings' idle time.
  absl::Time Now() const;
  // The listings read by ListFrames pages and WatchTree snapshots (server/listing.h).
  ListingCache* listings() { return listings_.get(); }
  // The mirror events the WatchTree streams of unauthenticated callers share.
  SharedMirrorEvents* mirror_events() { return mirror_events_.get(); }

  // Counts a finished call of `method` (errors when !ok).
  void Count(Method method, bool ok);

  // The one check at the top of every handler: UNAVAILABLE once shutting down, then who calls
  // and whether their role may call `method` (AuthorizeMethod, server/request_auth.h).
  // Frame-level checks follow in each handler, once the request's frames are known.
  absl::StatusOr<Caller> Authorize(const grpc::CallbackServerContext& context, Method method) const;

 private:
  grpc::ServerUnaryReactor* Finish(grpc::CallbackServerContext* context, Method method,
                                   const absl::Status& status);
  // PutFrames and DeleteFrames: authorize, convert, check the frames the caller may write,
  // submit; `answer` fills the response from the committed event.
  template <typename Request>
  grpc::ServerUnaryReactor* SubmitWrite(grpc::CallbackServerContext* context, Method method,
                                        const Request& request,
                                        std::function<void(const ChangeEvent&)> answer);
  // Answers a write submitted to the write path (from its committer thread, or inline).
  void FinishWrite(grpc::ServerUnaryReactor* reactor, Method method, const absl::Status& status);
  // The snapshot at `revision` (0: the newest).
  absl::StatusOr<std::shared_ptr<const Snapshot>> SnapshotFor(int64_t revision) const;
  // Runs `read` (absl::Status(const Snapshot&), which fills the response) on the snapshot at
  // `revision` and finishes the call with its status. On a replica asked for a revision it has
  // not applied yet, the read is parked (no thread waits) until the revision arrives or
  // replica_read_wait passes.
  // `snapshot_error`, if set, turns the error of a revision that is not there (not retained,
  // or not applied on a replica when its wait ends) into the one the method documents.
  template <typename Read>
  grpc::ServerUnaryReactor* ReadAt(
      grpc::CallbackServerContext* context, Method method, int64_t revision, Read read,
      std::function<absl::Status(const absl::Status&)> snapshot_error = nullptr);
  // A parked read's status, once its revision arrived, its wait ran out or shutdown began.
  absl::Status RunParkedRead(int64_t revision, absl::Time deadline,
                             absl::FunctionRef<absl::Status()> run) const;
  FrameTreeService(ServiceOptions options, std::unique_ptr<FrameTree> tree,
                   std::unique_ptr<store::Store> store, std::string incarnation);
  void SweepExpired();

  ServiceOptions options_;
  std::unique_ptr<store::Store> store_;
  std::unique_ptr<FrameTree> tree_;
  const std::string incarnation_;
  std::unique_ptr<WatchHub> hub_;
  std::unique_ptr<SharedLookups> shared_lookups_;  // of the WatchTransform streams
  std::unique_ptr<ListingCache> listings_;         // of ListFrames pages and WatchTree snapshots
  std::unique_ptr<SharedMirrorEvents> mirror_events_;
  std::unique_ptr<RevisionWaiters> waiters_;  // replicated stores only
  std::atomic<bool> shutting_down_{false};    // BeginShutdown ran
  std::unique_ptr<WritePath> writes_;
  absl::Time start_time_;
  MethodCounters counters_;
  absl::Notification stop_sweeper_;
  std::thread sweeper_;
  // LookupBatch's request and response live on one arena per call, its first block sized for
  // a batch of about a thousand lookups; up to 8 arenas kept for reuse.
  ArenaMessageAllocator<v1::LookupBatchRequest, v1::LookupBatchResponse> batch_allocator_{1 << 20,
                                                                                          8};
  // PutFrames' too, its first block sized for a batch of about a hundred sample upserts; up to
  // 32 kept for reuse.
  ArenaMessageAllocator<v1::PutFramesRequest, v1::PutFramesResponse> put_allocator_{64 << 10, 32};
};

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_SERVICE_H_
