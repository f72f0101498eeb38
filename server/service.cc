#include "server/service.h"

#include <memory>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "frametree/core/status_macros.h"
#include "server/errors.h"
#include "server/listing.h"
#include "server/log.h"
#include "server/mirror_feed.h"
#include "server/request_auth.h"
#include "server/watch_hub.h"
#include "server/watchers.h"

namespace frametree::server {

absl::StatusOr<std::unique_ptr<FrameTreeService>> FrameTreeService::Create(
    FrameTreeOptions tree_options, ServiceOptions options, std::unique_ptr<store::Store> store) {
  FRAMETREE_ASSIGN_OR_RETURN(store::PersistedState state, store->Load());
  std::unique_ptr<FrameTree> tree;
  if (state.revision == 0 && state.frames.empty()) {
    tree = std::make_unique<FrameTree>(std::move(tree_options));
  } else {
    absl::StatusOr<std::unique_ptr<FrameTree>> restored = FrameTree::Restore(
        std::move(tree_options), state.revision, state.commit_time_ns, state.frames);
    if (!restored.ok()) {
      return absl::DataLossError(
          absl::StrCat("store ", store->Describe(),
                       " does not hold a valid tree: ", restored.status().message()));
    }
    tree = *std::move(restored);
  }
  return std::unique_ptr<FrameTreeService>(new FrameTreeService(
      options, std::move(tree), std::move(store),
      state.incarnation.empty() ? store::NewIncarnation() : state.incarnation));
}

FrameTreeService::FrameTreeService(ServiceOptions options, std::unique_ptr<FrameTree> tree,
                                   std::unique_ptr<store::Store> store, std::string incarnation)
    : options_(options),
      store_(std::move(store)),
      tree_(std::move(tree)),
      incarnation_(std::move(incarnation)),
      hub_(std::make_unique<WatchHub>(options.max_watchers, options.watch_fanout_threads)),
      shared_lookups_(std::make_unique<SharedLookups>()),
      listings_(std::make_unique<ListingCache>()),
      mirror_events_(std::make_unique<SharedMirrorEvents>()),
      waiters_(store_->replicated() == nullptr
                   ? nullptr
                   : std::make_unique<RevisionWaiters>([this] { return tree_->revision(); })),
      writes_(std::make_unique<WritePath>(tree_.get(), store_.get(), options.max_frames,
                                          [this] {
                                            hub_->NotifyAll();
                                            if (waiters_) waiters_->Notify();
                                          })),
      start_time_(absl::Now()) {
  SetMessageAllocatorFor_LookupBatch(&batch_allocator_);
  SetMessageAllocatorFor_PutFrames(&put_allocator_);
  if (options_.ttl_sweep_interval > absl::ZeroDuration()) {
    sweeper_ = std::thread([this] {
      while (!stop_sweeper_.WaitForNotificationWithTimeout(options_.ttl_sweep_interval)) {
        SweepExpired();
      }
    });
  }
}

FrameTreeService::~FrameTreeService() {
  stop_sweeper_.Notify();
  if (sweeper_.joinable()) sweeper_.join();
  writes_.reset();   // answers what is queued, then stops its thread
  waiters_.reset();  // answers parked reads, then stops its timer
  // Nothing is appended any more. A failed close loses nothing (SQLite: the log that could not
  // be folded is replayed on the next start), but is worth a line.
  if (absl::Status closed = store_->Close(); !closed.ok()) {
    LogWarning("closing the store: ", closed.ToString());
  }
}

void FrameTreeService::RevalidateWatches() { hub_->RevalidateAll(); }

void FrameTreeService::BeginShutdown(absl::Time deadline) {
  shutting_down_ = true;  // from now on every new call is answered UNAVAILABLE (Authorize)
  hub_->ShutdownAll();
  if (waiters_) waiters_->Shutdown();  // parked reads answer now rather than hold the shutdown
  // Let the UNAVAILABLE statuses reach the clients before the transports close.
  while (hub_->count() > 0 && absl::Now() < deadline) absl::SleepFor(absl::Milliseconds(2));
}

absl::string_view MethodName(Method method) {
  static constexpr absl::string_view kNames[] = {
      "PutFrames", "DeleteFrames", "ListFrames", "GetFrame",       "Lookup",  "LookupBatch",
      "Compose",   "Apply",        "WatchTree",  "WatchTransform", "GetStats"};
  static_assert(std::size(kNames) == static_cast<size_t>(Method::kCount));
  return kNames[static_cast<int>(method)];
}

absl::StatusOr<Caller> FrameTreeService::Authorize(const grpc::CallbackServerContext& context,
                                                   Method method) const {
  if (shutting_down_.load(std::memory_order_relaxed)) {
    // Answered here, retryably, rather than dropped (CANCELLED) once gRPC itself stops.
    v1::ErrorDetail detail;
    detail.set_revision(tree_->revision());
    return WithDetail(absl::UnavailableError(absl::StrCat(
                          "server shutting down: ", MethodName(method),
                          " was not run; retry on another server or once this one is back")),
                      detail);
  }
  return AuthorizeMethod(options_.auth.get(), context, method);
}

void FrameTreeService::Count(Method method, bool ok) { counters_.Count(method, ok); }

grpc::ServerUnaryReactor* FrameTreeService::Finish(grpc::CallbackServerContext* context,
                                                   Method method, const absl::Status& status) {
  Count(method, status.ok());
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(ToGrpcStatus(status));
  return reactor;
}

absl::StatusOr<std::shared_ptr<const Snapshot>> FrameTreeService::SnapshotFor(
    int64_t revision) const {
  if (revision < 0) return InvalidField("at_revision", "", "must be >= 0 (0 = the newest)");
  if (revision == 0) return tree_->snapshot();
  absl::StatusOr<std::shared_ptr<const Snapshot>> snapshot = tree_->SnapshotAt(revision);
  if (!snapshot.ok()) {
    v1::ErrorDetail detail;
    detail.set_field("at_revision");
    detail.set_revision(tree_->revision());
    return WithDetail(absl::Status(snapshot.status().code(),
                                   absl::StrCat("at_revision: ", snapshot.status().message())),
                      detail);
  }
  return snapshot;
}

void FrameTreeService::SweepExpired() {
  writes_->SubmitExpiry(absl::ToUnixNanos(Now()));
  listings_->DropIdle(Now());  // an idle server lets go of the snapshots its listings pinned
}

absl::Time FrameTreeService::Now() const {
  return tree_->options().clock ? absl::FromUnixNanos(tree_->options().clock()) : absl::Now();
}

}  // namespace frametree::server
