#include "server/service.h"

#include <grpcpp/alarm.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "frametree/core/frame_name.h"
#include "frametree/core/packed_points.h"
#include "frametree/core/status_macros.h"
#include "server/errors.h"
#include "server/frame_access.h"
#include "server/log.h"
#include "server/overflow.h"
#include "server/watch_hub.h"
#include "server/write_errors.h"

namespace frametree::server {

// ----------------------------------------------------------------------------- watch streams

// The lookups of the WatchTransform streams at the newest revision, one per distinct request:
// 100 streams watching the same pair share, per commit, one path signature, one lookup and one
// serialized event (written as the same bytes to every stream).
class SharedLookups {
 public:
  class Entry {
   public:
    Entry(const Snapshot& snapshot, absl::string_view target, absl::string_view source)
        : signature_(PairSignature::At(snapshot, target, source)) {}
    // What the pair's transform depends on at the entry's revision.
    const PairSignature& signature() const { return signature_; }
    // The lookup at the entry's revision (`snapshot`), made by the first stream that needs it
    // (a stream whose path did not change needs none).
    // `caller`: whose streams share the entry (its key names them when the path is sent).
    const absl::StatusOr<LookupResult>& result(const Snapshot& snapshot, const LookupSpec& spec,
                                               const Caller& caller) const {
      std::call_once(once_, [&] {
        result_ = RunLookup(snapshot, spec);
        v1::WatchTransformEvent event;
        if (result_.ok()) {
          ToProto(*result_, event.mutable_value());
          RedactPath(caller, event.mutable_value());
        } else {
          *event.mutable_error() = DetailOf(RedactError(caller, result_.status()));
          event.mutable_error()->set_revision(snapshot.revision());
        }
        grpc::Slice slice(event.SerializeAsString());
        bytes_ = grpc::ByteBuffer(&slice, 1);
      });
      return result_;
    }
    // The WatchTransformEvent for result(), serialized; valid once result() has run.
    const grpc::ByteBuffer& bytes() const { return bytes_; }

   private:
    const PairSignature signature_;
    mutable std::once_flag once_;
    mutable absl::StatusOr<LookupResult> result_;
    mutable grpc::ByteBuffer bytes_;
  };
  // The entry of `key` (a serialized LookupRequest of `target` and `source`) at `snapshot`,
  // made by the first caller for that revision.
  std::shared_ptr<const Entry> Get(const Snapshot& snapshot, const std::string& key,
                                   absl::string_view target, absl::string_view source) {
    {
      absl::MutexLock lock(&mu_);
      if (revision_ == snapshot.revision()) {
        auto it = entries_.find(key);
        if (it != entries_.end()) return it->second;
      }
    }
    auto entry = std::make_shared<const Entry>(snapshot, target, source);
    absl::MutexLock lock(&mu_);
    if (snapshot.revision() > revision_) {
      revision_ = snapshot.revision();
      entries_.clear();
    }
    if (snapshot.revision() == revision_) {
      // Another stream may have made it meanwhile: share that one.
      return entries_.emplace(key, entry).first->second;
    }
    return entry;
  }

 private:
  absl::Mutex mu_;
  int64_t revision_ ABSL_GUARDED_BY(mu_) = -1;
  std::map<std::string, std::shared_ptr<const Entry>> entries_ ABSL_GUARDED_BY(mu_);
};

namespace {

// The common state machine of a server-streaming watch: one write at a time, Finish exactly
// once (deferred while a write is in flight), unregistered and deleted in OnDone.
template <typename Event>
class StreamingWatcher : public grpc::ServerWriteReactor<Event>, public Watcher {
 public:
  StreamingWatcher(FrameTreeService* service, WatchHub* hub, Method method,
                   const grpc::CallbackServerContext& context)
      : Watcher(context.peer()), service_(service), hub_(hub), method_(method), context_(context) {}

  // The caller is authenticated again (the context lives until OnDone, after the hub's walks;
  // its metadata and auth context do not change) and must still be allowed the stream.
  void Revalidate() override {
    absl::StatusOr<Caller> caller = service_->Authorize(context_, method_);
    absl::MutexLock lock(&mu_);
    if (done_) return;
    absl::Status s = caller.ok() ? Reauthorize(*caller) : caller.status();
    if (!s.ok()) {
      absl::Status ended(
          s.code(),
          absl::StrCat("credentials reloaded: this stream is no longer allowed: ", s.message()));
      s.ForEachPayload([&](absl::string_view url, const absl::Cord& payload) {
        ended.SetPayload(url, payload);
      });
      FinishLocked(ToGrpcStatus(ended));
    }
  }

  void Poke() override {
    absl::MutexLock lock(&mu_);
    if (!done_ && !writing_) Next();
  }
  void Stop(const absl::Status& status) override {
    absl::MutexLock lock(&mu_);
    FinishLocked(ToGrpcStatus(status));
  }
  void OnWriteDone(bool ok) override {
    absl::MutexLock lock(&mu_);
    writing_ = false;
    event_owner_.reset();
    if (finish_wanted_) {
      FinishNow(*finish_wanted_);
    } else if (!ok) {
      FinishLocked(grpc::Status(grpc::StatusCode::CANCELLED, "stream closed by the client"));
    } else if (!done_) {
      Next();
    }
  }
  void OnCancel() override {
    absl::MutexLock lock(&mu_);
    FinishLocked(grpc::Status::CANCELLED);
  }
  void OnDone() override {
    if (registered_) hub_->Remove(this);
    service_->Count(method_, final_ok_);
    if (ReadyToDelete()) delete this;
  }

 protected:
  // With `start` OK (the request was valid), registers with the hub and sends what there is;
  // otherwise, or when the hub refuses, finishes with that error. Call last in a constructor.
  void RegisterOrFinish(const absl::Status& start) {
    absl::Status status = start.ok() ? hub_->Add(this) : start;
    if (!status.ok()) {
      absl::MutexLock lock(&mu_);
      FinishLocked(ToGrpcStatus(status));
      return;
    }
    registered_ = true;
    absl::MutexLock lock(&mu_);
    if (!done_) Next();
  }
  // Finds the next event to send and writes it, or returns if there is none yet.
  virtual void Next() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) = 0;
  // Called once from OnDone: false if a pending callback (a timer) will delete the reactor.
  virtual bool ReadyToDelete() { return true; }
  // Whether `caller` (after a reload) may go on watching; on OK it becomes the stream's caller.
  virtual absl::Status Reauthorize(const Caller& caller) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) = 0;

  void Write(Event event) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    event_ = std::move(event);
    writing_ = true;
    this->StartWrite(&event_);
  }
  // Writes `*event` without a copy: `owner` keeps it alive and unchanged until the write is
  // done. (A grpc::ByteBuffer has no move: every copy and destruction of one is a call into
  // gRPC core; the two copies Write makes cost about 1.3k instructions a stream per commit.)
  void WriteShared(const Event* event, std::shared_ptr<const void> owner)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    event_owner_ = std::move(owner);
    writing_ = true;
    this->StartWrite(event);
  }
  void FinishLocked(const grpc::Status& status) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (done_) return;
    done_ = true;
    if (writing_) {
      finish_wanted_ = status;
    } else {
      FinishNow(status);
    }
  }

  absl::Mutex mu_;
  bool done_ ABSL_GUARDED_BY(mu_) = false;

 private:
  // By value: `status` may be the deferred *finish_wanted_, which is reset here.
  void FinishNow(grpc::Status status) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    finish_wanted_.reset();
    final_ok_ = status.ok() || status.error_code() == grpc::StatusCode::CANCELLED;
    this->Finish(status);
  }

  FrameTreeService* const service_;
  WatchHub* const hub_;
  const Method method_;
  const grpc::CallbackServerContext& context_;
  bool registered_ = false;
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  std::optional<grpc::Status> finish_wanted_ ABSL_GUARDED_BY(mu_);
  bool final_ok_ = true;
  Event event_ ABSL_GUARDED_BY(mu_);
  std::shared_ptr<const void> event_owner_ ABSL_GUARDED_BY(mu_);  // of a WriteShared event
};

// An error about the frame a request field names, with both in its detail.
absl::Status FrameError(const absl::Status& status, absl::string_view frame,
                        absl::string_view field) {
  v1::ErrorDetail detail;
  detail.set_frame(std::string(frame));
  detail.set_field(std::string(field));
  return WithDetail(status, detail);
}

// Is `name` in the subtree of `root` in `snapshot`?
bool InSubtree(const Snapshot& snapshot, absl::string_view name, absl::string_view root) {
  std::string current(name);
  for (int guard = 0; guard < 1 << 20; ++guard) {
    if (current == root) return true;
    absl::StatusOr<FrameRecord> record = snapshot.GetFrame(current, false);
    if (!record.ok() || record->parent.empty()) return false;
    current = record->parent;
  }
  return false;
}

class TreeWatcher final : public StreamingWatcher<v1::WatchTreeEvent> {
 public:
  TreeWatcher(FrameTreeService* service, FrameTree* tree, WatchHub* hub,
              const grpc::CallbackServerContext& context, const v1::WatchTreeRequest& request,
              const absl::StatusOr<Caller>& caller)
      : StreamingWatcher(service, hub, Method::kWatchTree, context),
        tree_(tree),
        root_(request.root()) {
    if (caller.ok()) {
      absl::MutexLock lock(&mu_);
      caller_ = *caller;
    }
    // Without a caller the stream ends at once with the authorization error.
    RegisterOrFinish(caller.ok() ? Start(request) : caller.status());
  }

 private:
  // In the constructor, before the stream is registered: nothing else runs on it yet.
  absl::Status Start(const v1::WatchTreeRequest& request) ABSL_NO_THREAD_SAFETY_ANALYSIS {
    if (!root_.empty()) FRAMETREE_RETURN_IF_ERROR(CheckFrameName(root_, "root"));
    if (request.start_after_revision() < 0) {
      return InvalidField("start_after_revision", "", "must be >= 0 (0 = the current tree first)");
    }
    if (request.start_after_revision() == 0) {
      // The current tree as one snapshot event, then every change after it.
      std::shared_ptr<const Snapshot> snapshot = tree_->snapshot();
      FRAMETREE_ASSIGN_OR_RETURN(std::vector<FrameRecord> frames,
                                 snapshot->ListFrames(root_, true));
      SortParentsFirst(frames);
      first_.set_revision(snapshot->revision());
      *first_.mutable_commit_time() = ToTimestamp(snapshot->commit_time_ns());
      first_.set_snapshot(true);
      for (const FrameRecord& frame : frames) {
        if (!caller_.MayRead(frame.name)) continue;
        v1::FrameChange* change = first_.add_changes();
        change->set_kind(v1::FrameChange::KIND_CREATED);
        ToProto(frame, change->mutable_frame());
      }
      has_first_ = true;
      last_sent_ = snapshot->revision();
      return absl::OkStatus();
    }
    last_sent_ = request.start_after_revision();
    absl::StatusOr<std::vector<std::shared_ptr<const ChangeEvent>>> events =
        tree_->ChangesSince(last_sent_);
    if (!events.ok()) return WithDetail(events.status(), RevisionDetail());
    return absl::OkStatus();
  }

  v1::ErrorDetail RevisionDetail() const {
    v1::ErrorDetail detail;
    detail.set_revision(tree_->revision());
    return detail;
  }

  void Next() override ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (has_first_) {
      has_first_ = false;
      Write(first_);
      first_.Clear();
      return;
    }
    while (true) {
      absl::StatusOr<std::vector<std::shared_ptr<const ChangeEvent>>> events =
          tree_->ChangesSince(last_sent_);
      if (!events.ok()) {
        FinishLocked(FellBehind());
        return;
      }
      if (events->empty()) return;
      for (const std::shared_ptr<const ChangeEvent>& event : *events) {
        last_sent_ = event->revision;
        v1::WatchTreeEvent out;
        if (!Convert(*event, &out)) {
          FinishLocked(FellBehind());
          return;
        }
        if ((root_.empty() && !caller_.authenticated()) || out.changes_size() > 0) {
          Write(out);
          return;
        }
      }
    }
  }

  // The event as sent to this watcher (only frames under root_); false if the snapshots it
  // needs were compacted meanwhile.
  bool Convert(const ChangeEvent& event, v1::WatchTreeEvent* out)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    absl::StatusOr<std::shared_ptr<const Snapshot>> after = tree_->SnapshotAt(event.revision);
    if (!after.ok()) return false;
    ToProto(event, after->get(), out);
    if (caller_.authenticated()) {
      auto* changes = out->mutable_changes();
      for (int i = changes->size() - 1; i >= 0; --i) {
        if (!caller_.MayRead(changes->Get(i).frame().name())) changes->DeleteSubrange(i, 1);
      }
    }
    if (root_.empty()) return true;
    absl::StatusOr<std::shared_ptr<const Snapshot>> before = tree_->SnapshotAt(event.revision - 1);
    // A deleted frame is only in the revision before: without it, membership is unknown.
    for (const FrameChange& change : event.changes) {
      const bool gone = change.kind == ChangeKind::kDeleted || change.kind == ChangeKind::kExpired;
      if (gone && !before.ok()) return false;
    }
    auto* changes = out->mutable_changes();
    for (int i = changes->size() - 1; i >= 0; --i) {
      const std::string& name = changes->Get(i).frame().name();
      const bool inside =
          InSubtree(**after, name, root_) || (before.ok() && InSubtree(**before, name, root_));
      if (!inside) changes->DeleteSubrange(i, 1);
    }
    return true;
  }

  grpc::Status FellBehind() const {
    return ToGrpcStatus(WithDetail(absl::ResourceExhaustedError(absl::StrCat(
                                       "watch fell behind: revisions after ", last_sent_,
                                       " are no longer retained (the server keeps the last ",
                                       tree_->options().retained_revisions,
                                       "); re-read with ListFrames and watch from its revision")),
                                   RevisionDetail()));
  }

  FrameTree* const tree_;
  const std::string root_;
  absl::Status Reauthorize(const Caller& caller) override ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (!root_.empty()) FRAMETREE_RETURN_IF_ERROR(caller.CheckRead(root_, "root"));
    caller_ = caller;  // its prefixes filter the events from now on
    return absl::OkStatus();
  }

  Caller caller_ ABSL_GUARDED_BY(mu_);
  int64_t last_sent_ ABSL_GUARDED_BY(mu_) = 0;
  bool has_first_ ABSL_GUARDED_BY(mu_) = false;
  v1::WatchTreeEvent first_ ABSL_GUARDED_BY(mu_);
};

// Writes pre-serialized WatchTransformEvents (SharedLookups::Entry::bytes): the method is
// registered raw, so a commit serializes its event once, not once per stream.
class TransformWatcher final : public StreamingWatcher<grpc::ByteBuffer> {
 public:
  TransformWatcher(FrameTreeService* service, FrameTree* tree, WatchHub* hub,
                   SharedLookups* lookups, const grpc::CallbackServerContext& context,
                   const v1::WatchTransformRequest& request, const absl::StatusOr<Caller>& caller)
      : StreamingWatcher(service, hub, Method::kWatchTransform, context),
        tree_(tree),
        lookups_(lookups),
        key_(SharingKey(request, caller)),
        lookup_(request.lookup()),
        target_(request.lookup().target_frame()),
        source_(request.lookup().source_frame()) {
    if (caller.ok()) {
      absl::MutexLock lock(&mu_);
      caller_ = *caller;
    }
    RegisterOrFinish(caller.ok() ? Start(request, *caller) : caller.status());
  }

 private:
  absl::Status Start(const v1::WatchTransformRequest& request, const Caller& caller) {
    if (!request.has_lookup()) return InvalidField("lookup", "", "required");
    FRAMETREE_RETURN_IF_ERROR(CheckLookup(caller, request.lookup(), "lookup"));
    FRAMETREE_ASSIGN_OR_RETURN(spec_, FromProto(request.lookup(), "lookup"));
    if (!spec_.fixed_frame.empty()) {
      return InvalidField("lookup.fixed_frame", "", "time travel cannot be watched");
    }
    if (request.lookup().at_revision() != 0) {
      return InvalidField("lookup.at_revision", "", "a watch follows the newest revision");
    }
    if (request.has_min_interval()) {
      FRAMETREE_ASSIGN_OR_RETURN(TimeNs interval,
                                 FromProto(request.min_interval(), "min_interval"));
      min_interval_ = absl::Nanoseconds(interval);
    }
    deadband_angle_ = request.deadband_angle_rad();
    deadband_distance_ = request.deadband_distance_m();
    if (!std::isfinite(deadband_angle_) || deadband_angle_ < 0) {
      return InvalidField("deadband_angle_rad", "", "must be finite and >= 0");
    }
    if (!std::isfinite(deadband_distance_) || deadband_distance_ < 0) {
      return InvalidField("deadband_distance_m", "", "must be finite and >= 0");
    }
    return absl::OkStatus();
  }

  void Next() override ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (alarm_pending_) return;
    std::shared_ptr<const Snapshot> snapshot = tree_->snapshot();
    if (snapshot->revision() == seen_revision_) return;
    seen_revision_ = snapshot->revision();
    std::shared_ptr<const SharedLookups::Entry> entry =
        lookups_->Get(*snapshot, key_, target_, source_);
    // Has anything on the path changed since the entry this stream saw last?
    const bool changed = seen_ == nullptr || entry->signature() != seen_->signature();
    seen_ = entry;
    if (!changed) return;
    const absl::StatusOr<LookupResult>& result = entry->result(*snapshot, spec_, caller_);
    if (result.ok() && last_sent_ && !last_error_ &&
        (deadband_angle_ > 0 || deadband_distance_ > 0) &&
        last_sent_->RotationAngleTo(result->X_TS) <= deadband_angle_ &&
        last_sent_->TranslationDistanceTo(result->X_TS) <= deadband_distance_) {
      return;  // inside the deadband: nothing to tell
    }
    const absl::Time now = absl::Now();
    if (min_interval_ > absl::ZeroDuration() && now < last_write_time_ + min_interval_) {
      // Too soon: wait, then send the newest value (coalescing what came meanwhile).
      seen_revision_ = -1;
      seen_ = nullptr;
      alarm_pending_ = true;
      alarm_.Set(absl::ToChronoTime(last_write_time_ + min_interval_), [this](bool) {
        bool remove = false;
        {
          absl::MutexLock lock(&mu_);
          alarm_pending_ = false;
          remove = on_done_called_;
          if (!done_ && !remove) Next();
        }
        if (remove) delete this;  // OnDone ran while the timer was pending
      });
      return;
    }
    last_write_time_ = now;
    // What the client has been told, for the deadband: set only when it is sent.
    if (result.ok()) {
      last_sent_ = result->X_TS;
      last_error_ = false;
    } else {
      last_error_ = true;
    }
    const grpc::ByteBuffer* bytes = &entry->bytes();
    WriteShared(bytes, std::move(entry));
  }

  // Streams of the same lookup share its events; with include_path, only streams of one
  // credential (the path is filtered by its prefixes).
  static std::string SharingKey(const v1::WatchTransformRequest& request,
                                const absl::StatusOr<Caller>& caller) {
    std::string key = request.lookup().SerializeAsString();
    if (request.lookup().include_path() && caller.ok() && caller->authenticated()) {
      absl::StrAppend(&key, "\n", caller->name());
    }
    return key;
  }

  absl::Status Reauthorize(const Caller& caller) override ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    FRAMETREE_RETURN_IF_ERROR(CheckLookup(caller, lookup_, "lookup"));
    caller_ = caller;
    return absl::OkStatus();
  }

  bool ReadyToDelete() override {
    absl::MutexLock lock(&mu_);
    on_done_called_ = true;
    if (alarm_pending_) alarm_.Cancel();  // its callback deletes this reactor
    return !alarm_pending_;
  }

  FrameTree* const tree_;
  SharedLookups* const lookups_;
  const std::string key_;  // streams with the same key share lookups (SharingKey)
  const v1::LookupRequest lookup_;
  const std::string target_, source_;
  Caller caller_ ABSL_GUARDED_BY(mu_);
  LookupSpec spec_;
  bool on_done_called_ ABSL_GUARDED_BY(mu_) = false;
  // The entry of the last revision this stream looked at (its path signature).
  std::shared_ptr<const SharedLookups::Entry> seen_ ABSL_GUARDED_BY(mu_);
  int64_t seen_revision_ ABSL_GUARDED_BY(mu_) = -1;
  std::optional<RigidTransform> last_sent_ ABSL_GUARDED_BY(mu_);
  bool last_error_ ABSL_GUARDED_BY(mu_) = false;
  absl::Duration min_interval_ = absl::ZeroDuration();
  double deadband_angle_ = 0;
  double deadband_distance_ = 0;
  absl::Time last_write_time_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  bool alarm_pending_ ABSL_GUARDED_BY(mu_) = false;
  grpc::Alarm alarm_;
};

}  // namespace

// ----------------------------------------------------------------------------- service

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
  return std::unique_ptr<FrameTreeService>(
      new FrameTreeService(options, std::move(tree), std::move(store)));
}

FrameTreeService::FrameTreeService(ServiceOptions options, std::unique_ptr<FrameTree> tree,
                                   std::unique_ptr<store::Store> store)
    : options_(options),
      store_(std::move(store)),
      tree_(std::move(tree)),
      hub_(std::make_unique<WatchHub>(options.max_watchers, options.watch_fanout_threads)),
      shared_lookups_(std::make_unique<SharedLookups>()),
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
  if (options_.auth == nullptr) return Caller();
  FRAMETREE_ASSIGN_OR_RETURN(Caller caller, options_.auth->Authenticate(context));
  FRAMETREE_RETURN_IF_ERROR(caller.Require(RequiredRole(method), MethodName(method)));
  return caller;
}

void FrameTreeService::Count(Method method, bool ok) {
  calls_[static_cast<int>(method)].fetch_add(1, std::memory_order_relaxed);
  if (!ok) errors_[static_cast<int>(method)].fetch_add(1, std::memory_order_relaxed);
}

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

template <typename Read>
grpc::ServerUnaryReactor* FrameTreeService::ReadAt(grpc::CallbackServerContext* context,
                                                   Method method, int64_t revision, Read read) {
  auto run = [this, revision, read = std::move(read)]() -> absl::Status {
    absl::StatusOr<std::shared_ptr<const Snapshot>> snapshot = SnapshotFor(revision);
    if (!snapshot.ok()) return snapshot.status();
    return read(**snapshot);
  };
  // A replica asked for a revision another replica committed, which may still be on its way.
  if (waiters_ == nullptr || revision <= tree_->revision()) {
    return Finish(context, method, run());
  }
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const absl::Time deadline = absl::Now() + options_.replica_read_wait;
  waiters_->RunAt(
      revision, deadline,
      [this, reactor, method, revision, deadline, run = std::move(run)]() mutable {
        absl::Status status;
        if (revision > tree_->revision() && shutting_down_.load()) {
          // Parked reads are answered at once when the server goes down: say so, with a code that
          // tells the client to try another replica.
          status = absl::UnavailableError(
              absl::StrCat("at_revision: revision ", revision,
                           " is not applied on this replica yet and the server is shutting down; "
                           "retry on another replica"));
        } else {
          status = run();
          if (!status.ok() && revision > tree_->revision() && absl::Now() >= deadline &&
              options_.replica_read_wait > absl::ZeroDuration()) {
            absl::Status waited(status.code(),
                                absl::StrCat(status.message(), "; this replica waited ",
                                             absl::FormatDuration(options_.replica_read_wait),
                                             " for it (--replica_read_wait)"));
            status.ForEachPayload([&](absl::string_view url, const absl::Cord& payload) {
              waited.SetPayload(url, payload);
            });
            status = std::move(waited);
          }
        }
        Count(method, status.ok());
        reactor->Finish(ToGrpcStatus(status));
      });
  return reactor;
}

void FrameTreeService::SweepExpired() {
  writes_->SubmitExpiry(tree_->options().clock ? tree_->options().clock()
                                               : absl::ToUnixNanos(absl::Now()));
}

template <typename Request>
grpc::ServerUnaryReactor* FrameTreeService::SubmitWrite(
    grpc::CallbackServerContext* context, Method method, const Request& request,
    std::function<void(const ChangeEvent&)> answer) {
  absl::StatusOr<Caller> caller = Authorize(*context, method);
  if (!caller.ok()) return Finish(context, method, caller.status());
  std::vector<UnsetFields> unset;
  absl::StatusOr<WriteBatch> batch = FromProto(request, options_.limits, &unset);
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
      ResolveUnset(base, defaults, unset, batch);
      return absl::OkStatus();
    };
  }
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  writes_->Submit(
      *std::move(batch),
      [this, reactor, method, &request, caller = *caller, answer = std::move(answer)](auto event) {
        if (event.ok()) answer(**event);
        FinishWrite(reactor, method,
                    WireWriteError(event.status(), request, [&caller](absl::string_view frame) {
                      return caller.MayRead(frame);
                    }));
      },
      std::move(check));
  return reactor;
}

grpc::ServerUnaryReactor* FrameTreeService::PutFrames(grpc::CallbackServerContext* context,
                                                      const v1::PutFramesRequest* request,
                                                      v1::PutFramesResponse* response) {
  return SubmitWrite(context, Method::kPutFrames, *request, [response](const ChangeEvent& event) {
    response->set_revision(event.revision);
    *response->mutable_commit_time() = ToTimestamp(event.commit_time_ns);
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

grpc::ServerUnaryReactor* FrameTreeService::ListFrames(grpc::CallbackServerContext* context,
                                                       const v1::ListFramesRequest* request,
                                                       v1::ListFramesResponse* response) {
  absl::StatusOr<Caller> caller = Authorize(*context, Method::kListFrames);
  if (!caller.ok()) return Finish(context, Method::kListFrames, caller.status());
  if (!request->root().empty()) {
    if (absl::Status s = CheckFrameName(request->root(), "root"); !s.ok()) {
      return Finish(context, Method::kListFrames, s);
    }
  }
  return ReadAt(context, Method::kListFrames, request->at_revision(),
                [request, response, caller = *std::move(caller)](const Snapshot& snapshot) {
                  absl::StatusOr<std::vector<FrameRecord>> frames =
                      snapshot.ListFrames(request->root(), true);
                  if (!frames.ok() && frames.status().code() == absl::StatusCode::kNotFound &&
                      !caller.MayRead(request->root())) {
                    // A root the caller may not read answers alike whether it exists or not.
                    frames = std::vector<FrameRecord>();
                  }
                  if (!frames.ok()) return FrameError(frames.status(), request->root(), "root");
                  SortParentsFirst(*frames);
                  response->set_revision(snapshot.revision());
                  // A caller limited to prefixes sees only the frames it may read.
                  for (const FrameRecord& frame : *frames) {
                    if (caller.MayRead(frame.name)) ToProto(frame, response->add_frames());
                  }
                  return absl::OkStatus();
                });
}

grpc::ServerUnaryReactor* FrameTreeService::GetFrame(grpc::CallbackServerContext* context,
                                                     const v1::GetFrameRequest* request,
                                                     v1::GetFrameResponse* response) {
  absl::StatusOr<Caller> caller = Authorize(*context, Method::kGetFrame);
  if (!caller.ok()) return Finish(context, Method::kGetFrame, caller.status());
  if (absl::Status s = CheckFrameName(request->name(), "name"); !s.ok()) {
    return Finish(context, Method::kGetFrame, s);
  }
  if (absl::Status s = caller->CheckRead(request->name(), "name"); !s.ok()) {
    return Finish(context, Method::kGetFrame, s);
  }
  return ReadAt(context, Method::kGetFrame, request->at_revision(),
                [request, response](const Snapshot& snapshot) {
                  absl::StatusOr<FrameRecord> frame = snapshot.GetFrame(request->name(), true);
                  if (!frame.ok()) return FrameError(frame.status(), request->name(), "name");
                  response->set_revision(snapshot.revision());
                  ToProto(*frame, response->mutable_frame());
                  return absl::OkStatus();
                });
}

grpc::ServerUnaryReactor* FrameTreeService::Lookup(grpc::CallbackServerContext* context,
                                                   const v1::LookupRequest* request,
                                                   v1::LookupResponse* response) {
  absl::StatusOr<Caller> caller = Authorize(*context, Method::kLookup);
  if (!caller.ok()) return Finish(context, Method::kLookup, caller.status());
  absl::StatusOr<LookupSpec> spec = FromProto(*request, "");
  if (!spec.ok()) return Finish(context, Method::kLookup, spec.status());
  if (absl::Status s = CheckLookup(*caller, *request, ""); !s.ok()) {
    return Finish(context, Method::kLookup, s);
  }
  return ReadAt(
      context, Method::kLookup, request->at_revision(),
      [response, spec = *std::move(spec), caller = *std::move(caller)](const Snapshot& snapshot) {
        absl::StatusOr<LookupResult> result = RunLookup(snapshot, spec);
        if (!result.ok()) return RedactError(caller, result.status());
        ToProto(*result, response);
        RedactPath(caller, response);
        return absl::OkStatus();
      });
}

grpc::ServerUnaryReactor* FrameTreeService::LookupBatch(grpc::CallbackServerContext* context,
                                                        const v1::LookupBatchRequest* request,
                                                        v1::LookupBatchResponse* response) {
  absl::StatusOr<Caller> caller = Authorize(*context, Method::kLookupBatch);
  if (!caller.ok()) return Finish(context, Method::kLookupBatch, caller.status());
  if (request->lookups_size() > options_.limits.max_lookups_per_batch) {
    return Finish(
        context, Method::kLookupBatch,
        TooManyEntries("lookups", request->lookups_size(), options_.limits.max_lookups_per_batch));
  }
  return ReadAt(
      context, Method::kLookupBatch, request->at_revision(),
      [request, response, caller = *std::move(caller)](const Snapshot& snapshot) {
        response->set_revision(snapshot.revision());
        response->mutable_results()->Reserve(request->lookups_size());
        for (int i = 0; i < request->lookups_size(); ++i) {
          v1::LookupResult* out = response->add_results();
          absl::StatusOr<LookupSpec> spec =
              FromProto(request->lookups(i), absl::StrCat("lookups[", i, "]"));
          if (spec.ok()) {
            // A lookup the caller may not make is that entry's error, like any other.
            if (absl::Status s =
                    CheckLookup(caller, request->lookups(i), absl::StrCat("lookups[", i, "]"));
                !s.ok()) {
              spec = s;
            }
          }
          absl::StatusOr<LookupResult> result =
              spec.ok() ? RunLookup(snapshot, *spec) : absl::StatusOr<LookupResult>(spec.status());
          if (result.ok()) {
            ToProto(*result, out->mutable_response());
            RedactPath(caller, out->mutable_response());
          } else {
            // Only the lookup's own errors can name frames of its path.
            *out->mutable_error() =
                DetailOf(spec.ok() ? RedactError(caller, result.status()) : result.status());
          }
        }
        return absl::OkStatus();
      });
}

absl::StatusOr<RigidTransform> FrameTreeService::EvaluateTerm(const Snapshot& snapshot,
                                                              const v1::ComposeTerm& term,
                                                              absl::string_view field) const {
  RigidTransform X = RigidTransform::Identity();
  switch (term.term_case()) {
    case v1::ComposeTerm::kTransform: {
      FRAMETREE_ASSIGN_OR_RETURN(X, FromProto(term.transform(), absl::StrCat(field, ".transform")));
      break;
    }
    case v1::ComposeTerm::kLookup: {
      FRAMETREE_ASSIGN_OR_RETURN(LookupSpec spec,
                                 FromProto(term.lookup(), absl::StrCat(field, ".lookup")));
      FRAMETREE_ASSIGN_OR_RETURN(LookupResult result, RunLookup(snapshot, spec));
      X = result.X_TS;
      break;
    }
    case v1::ComposeTerm::TERM_NOT_SET:
      return InvalidField(field, "", "unset: give transform or lookup");
  }
  return term.invert() ? X.Inverse() : X;
}

grpc::ServerUnaryReactor* FrameTreeService::Compose(grpc::CallbackServerContext* context,
                                                    const v1::ComposeRequest* request,
                                                    v1::ComposeResponse* response) {
  absl::StatusOr<Caller> caller = Authorize(*context, Method::kCompose);
  if (!caller.ok()) return Finish(context, Method::kCompose, caller.status());
  if (request->terms_size() == 0) {
    return Finish(context, Method::kCompose,
                  InvalidField("terms", "", "empty: nothing to compose"));
  }
  if (request->terms_size() > options_.limits.max_compose_terms) {
    return Finish(
        context, Method::kCompose,
        TooManyEntries("terms", request->terms_size(), options_.limits.max_compose_terms));
  }
  for (int i = 0; i < request->terms_size(); ++i) {
    if (absl::Status s = CheckTerm(*caller, request->terms(i), absl::StrCat("terms[", i, "]"));
        !s.ok()) {
      return Finish(context, Method::kCompose, s);
    }
  }
  return ReadAt(context, Method::kCompose, request->at_revision(),
                [this, request, response, caller = *std::move(caller)](const Snapshot& snapshot) {
                  RigidTransform X = RigidTransform::Identity();
                  for (int i = 0; i < request->terms_size(); ++i) {
                    absl::StatusOr<RigidTransform> term =
                        EvaluateTerm(snapshot, request->terms(i), absl::StrCat("terms[", i, "]"));
                    if (!term.ok()) return RedactError(caller, term.status());
                    X = X * *term;
                    if (!IsFinite(X)) {
                      return ResultOverflow(absl::StrCat("terms[", i, "]"),
                                            "the product up to this term");
                    }
                  }
                  ToProto(X.Normalized(), response->mutable_transform());
                  response->set_revision(snapshot.revision());
                  return absl::OkStatus();
                });
}

grpc::ServerUnaryReactor* FrameTreeService::Apply(grpc::CallbackServerContext* context,
                                                  const v1::ApplyRequest* request,
                                                  v1::ApplyResponse* response) {
  auto fail = [&](const absl::Status& s) { return Finish(context, Method::kApply, s); };
  absl::StatusOr<Caller> caller = Authorize(*context, Method::kApply);
  if (!caller.ok()) return fail(caller.status());
  if (!request->has_transform()) return fail(InvalidField("transform", "", "required"));
  if (absl::Status s = CheckTerm(*caller, request->transform(), "transform"); !s.ok()) {
    return fail(s);
  }
  if (request->points_size() % 3 != 0) {
    return fail(InvalidField(
        "points", "",
        absl::StrCat("packed x,y,z triples expected, got ", request->points_size(), " numbers")));
  }
  if (request->vectors_size() % 3 != 0) {
    return fail(InvalidField(
        "vectors", "",
        absl::StrCat("packed x,y,z triples expected, got ", request->vectors_size(), " numbers")));
  }
  for (int i = 0; i < request->points_size(); ++i) {
    if (!std::isfinite(request->points(i))) {
      return fail(InvalidField(absl::StrCat("points[", i, "]"), "", "not finite"));
    }
  }
  for (int i = 0; i < request->vectors_size(); ++i) {
    if (!std::isfinite(request->vectors(i))) {
      return fail(InvalidField(absl::StrCat("vectors[", i, "]"), "", "not finite"));
    }
  }
  return ReadAt(
      context, Method::kApply, request->at_revision(),
      [this, request, response,
       caller = *std::move(caller)](const Snapshot& snapshot) -> absl::Status {
        absl::StatusOr<RigidTransform> term =
            EvaluateTerm(snapshot, request->transform(), "transform");
        if (!term.ok()) return RedactError(caller, term.status());
        const RigidTransform X_AB = *term;
        std::vector<RigidTransform> poses;
        poses.reserve(request->poses_size());
        for (int i = 0; i < request->poses_size(); ++i) {
          FRAMETREE_ASSIGN_OR_RETURN(const RigidTransform X_BC,
                                     FromProto(request->poses(i), absl::StrCat("poses[", i, "]")));
          poses.push_back(X_BC);
        }
        response->mutable_points()->Resize(request->points_size(), 0.0);
        TransformPackedPoints(
            X_AB, absl::MakeConstSpan(request->points().data(), request->points_size()),
            absl::MakeSpan(response->mutable_points()->mutable_data(), response->points_size()));
        response->mutable_vectors()->Resize(request->vectors_size(), 0.0);
        RotatePackedVectors(
            X_AB, absl::MakeConstSpan(request->vectors().data(), request->vectors_size()),
            absl::MakeSpan(response->mutable_vectors()->mutable_data(), response->vectors_size()));
        for (int i = 0; i < response->points_size(); ++i) {
          if (!std::isfinite(response->points(i))) {
            return ResultOverflow(absl::StrCat("points[", i, "]"), "X_AB applied to the point");
          }
        }
        for (int i = 0; i < response->vectors_size(); ++i) {
          if (!std::isfinite(response->vectors(i))) {
            return ResultOverflow(absl::StrCat("vectors[", i, "]"), "R_AB applied to the vector");
          }
        }
        for (size_t i = 0; i < poses.size(); ++i) {
          const RigidTransform X_AC = X_AB * poses[i];
          if (!IsFinite(X_AC)) return ResultOverflow(absl::StrCat("poses[", i, "]"), "X_AB * X_BC");
          ToProto(X_AC, response->add_poses());
        }
        ToProto(X_AB, response->mutable_transform());
        response->set_revision(snapshot.revision());
        return absl::OkStatus();
      });
}

grpc::ServerWriteReactor<v1::WatchTreeEvent>* FrameTreeService::WatchTree(
    grpc::CallbackServerContext* context, const v1::WatchTreeRequest* request) {
  return new TreeWatcher(this, tree_.get(), hub_.get(), *context, *request,
                         Authorize(*context, Method::kWatchTree));
}

grpc::ServerWriteReactor<grpc::ByteBuffer>* FrameTreeService::WatchTransform(
    grpc::CallbackServerContext* context, const grpc::ByteBuffer* request_bytes) {
  absl::StatusOr<Caller> caller = Authorize(*context, Method::kWatchTransform);
  v1::WatchTransformRequest request;
  if (caller.ok()) {
    // The method is registered raw (see TransformWatcher): the request is parsed here.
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
  return new TransformWatcher(this, tree_.get(), hub_.get(), shared_lookups_.get(), *context,
                              request, caller);
}

grpc::ServerUnaryReactor* FrameTreeService::GetStats(grpc::CallbackServerContext* context,
                                                     const v1::GetStatsRequest* /*request*/,
                                                     v1::GetStatsResponse* response) {
  if (absl::StatusOr<Caller> caller = Authorize(*context, Method::kGetStats); !caller.ok()) {
    return Finish(context, Method::kGetStats, caller.status());
  }
  std::shared_ptr<const Snapshot> snapshot = tree_->snapshot();
  response->set_revision(snapshot->revision());
  response->set_frames(snapshot->frame_count());
  int64_t samples = 0;
  if (absl::StatusOr<std::vector<FrameRecord>> frames = snapshot->ListFrames("", true);
      frames.ok()) {
    for (const FrameRecord& frame : *frames) samples += static_cast<int64_t>(frame.samples.size());
  }
  response->set_samples(samples);
  response->set_oldest_retained_revision(tree_->oldest_retained_revision());
  response->set_retained_revisions(tree_->retained_count());
  response->set_watchers(hub_->count());
  *response->mutable_start_time() = ToTimestamp(absl::ToUnixNanos(start_time_));
  // This call counts itself, so a client sees at least one GetStats call.
  Count(Method::kGetStats, true);
  for (int i = 0; i < static_cast<int>(Method::kCount); ++i) {
    v1::MethodStats* m = response->add_methods();
    m->set_method(std::string(MethodName(static_cast<Method>(i))));
    m->set_calls(calls_[i].load(std::memory_order_relaxed));
    m->set_errors(errors_[i].load(std::memory_order_relaxed));
  }
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

}  // namespace frametree::server
