#include "server/watchers.h"

#include <grpcpp/alarm.h>

#include <cmath>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "frametree/core/status_macros.h"
#include "google/protobuf/io/coded_stream.h"
#include "server/errors.h"
#include "server/listing.h"
#include "server/mirror_feed.h"
#include "server/request_auth.h"
#include "wire/frame_record.h"
#include "wire/lookup.h"
#include "wire/run_lookup.h"
#include "wire/time.h"

namespace frametree::server {

class SharedLookups::Entry {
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
        wire::ToProto(*result_, event.mutable_value());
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

std::shared_ptr<const SharedLookups::Entry> SharedLookups::Get(const Snapshot& snapshot,
                                                               const std::string& key,
                                                               absl::string_view target,
                                                               absl::string_view source) {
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

namespace {

// A snapshot event's frames, and its fields but the changes (revision, commit_time, the two
// flags) with room to spare.
constexpr int kSnapshotEventFrames = 1'000;
constexpr size_t kSnapshotEventOverhead = 64;
// The shortest keepalive interval a mirror stream may ask for.
constexpr TimeNs kMinKeepaliveNs = 10'000'000;

size_t FieldBytes(size_t size) {
  return 1 + google::protobuf::io::CodedOutputStream::VarintSize64(size) + size;
}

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
  FrameTreeService* service() const { return service_; }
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
  // done (a grpc::ByteBuffer has no move: every copy and destruction of one is a call into
  // gRPC core, which Write would make twice per stream and commit).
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

  bool writing() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return writing_; }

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

class TreeWatcher final : public StreamingWatcher<v1::WatchTreeEvent> {
 public:
  TreeWatcher(FrameTreeService* service, FrameTree* tree, WatchHub* hub,
              const grpc::CallbackServerContext& context, const v1::WatchTreeRequest& request,
              const absl::StatusOr<Caller>& caller)
      : StreamingWatcher(service, hub, Method::kWatchTree, context),
        tree_(tree),
        root_(request.root()),
        mirror_(request.mirror()) {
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
    if (request.has_keepalive_interval()) {
      if (!mirror_) return InvalidField("keepalive_interval", "", "applies to mirror streams only");
      FRAMETREE_ASSIGN_OR_RETURN(
          TimeNs interval, wire::FromProto(request.keepalive_interval(), "keepalive_interval"));
      if (interval < kMinKeepaliveNs) {
        return InvalidField("keepalive_interval", "", "must be at least 10 ms");
      }
      keepalive_ = absl::Nanoseconds(interval);
    }
    if (request.start_after_revision() == 0) {
      // The current tree as snapshot events (Next sends them a part at a time from the
      // listing), then every change after it.
      std::shared_ptr<const Snapshot> snapshot = tree_->snapshot();
      ListingCache& listings = *service()->listings();
      snapshot_ = listings.Find(snapshot->revision(), root_, service()->Now());
      if (snapshot_ == nullptr) {
        absl::StatusOr<std::shared_ptr<const Listing>> listing = MakeListing(snapshot, root_);
        if (!listing.ok() && mirror_ && absl::IsNotFound(listing.status())) {
          // A mirror of a subtree whose root does not exist (yet) holds nothing until it does.
          auto empty = std::make_shared<Listing>();
          empty->snapshot = snapshot;
          empty->root = root_;
          listing = std::shared_ptr<const Listing>(std::move(empty));
        }
        FRAMETREE_ASSIGN_OR_RETURN(snapshot_, std::move(listing));
        // Streams started at once on the same revision (a restart's reconnections) share it.
        if (snapshot_->order.size() > kSnapshotEventFrames) {
          listings.Put(snapshot_, service()->Now());
        }
      }
      last_sent_ = snapshot->revision();
      return absl::OkStatus();
    }
    last_sent_ = request.start_after_revision();
    // A mirror resuming hears at once that its stream is up (a progress event, if no change).
    progress_pending_ = mirror_;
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
    ArmKeepalive();
    if (snapshot_ != nullptr) {
      WriteSnapshotPart();
      return;
    }
    while (true) {
      absl::StatusOr<std::vector<std::shared_ptr<const ChangeEvent>>> events =
          tree_->ChangesSince(last_sent_);
      if (!events.ok()) {
        FinishLocked(FellBehind());
        return;
      }
      if (events->empty()) {
        if (mirror_ && (progress_pending_ || keepalive_due_)) WriteProgress();
        return;
      }
      for (const std::shared_ptr<const ChangeEvent>& event : *events) {
        last_sent_ = event->revision;
        if (mirror_) {
          std::shared_ptr<const v1::WatchTreeEvent> shared =
              caller_.authenticated() ? MakeMirrorEvent(*tree_, *event, StreamView{root_, caller_})
                                      : service()->mirror_events()->Get(*tree_, *event, root_);
          if (shared == nullptr) {
            FinishLocked(FellBehind());
            return;
          }
          if (shared->changes_size() > 0) {
            progress_pending_ = false;
            keepalive_due_ = false;
            last_write_ = absl::Now();
            const v1::WatchTreeEvent* written = shared.get();
            WriteShared(written, std::move(shared));
            return;
          }
          progress_pending_ = true;  // a revision the view did not see: tell the mirror
          continue;
        }
        v1::WatchTreeEvent out;
        if (!Convert(*event, &out)) {
          FinishLocked(FellBehind());
          return;
        }
        if ((root_.empty() && !caller_.authenticated()) || out.changes_size() > 0) {
          WriteEvent(std::move(out));
          return;
        }
      }
    }
  }

  // Mirror streams: every event says the server's newest revision; a write resets the
  // keepalive clock.
  void WriteEvent(v1::WatchTreeEvent out) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (mirror_) out.set_server_revision(tree_->revision());
    progress_pending_ = false;
    keepalive_due_ = false;
    last_write_ = absl::Now();
    Write(std::move(out));
  }

  // "Nothing in the view changed up to last_sent_".
  void WriteProgress() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    v1::WatchTreeEvent out;
    out.set_revision(last_sent_);
    out.set_progress(true);
    if (absl::StatusOr<std::shared_ptr<const Snapshot>> at = tree_->SnapshotAt(last_sent_);
        at.ok()) {
      *out.mutable_commit_time() = wire::ToTimestamp((*at)->commit_time_ns());
    }
    WriteEvent(std::move(out));
  }

  // Mirror streams: a timer every keepalive_ that asks for a progress event when nothing was
  // written for that long.
  void ArmKeepalive() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (!mirror_ || alarm_pending_ || done_) return;
    alarm_pending_ = true;
    alarm_.Set(absl::ToChronoTime(absl::Now() + keepalive_), [this](bool) {
      bool remove = false;
      {
        absl::MutexLock lock(&mu_);
        alarm_pending_ = false;
        remove = on_done_called_;
        if (!remove && !done_) {
          if (absl::Now() - last_write_ >= keepalive_ - absl::Milliseconds(1)) {
            keepalive_due_ = true;
          }
          if (!writing()) {
            Next();  // arms the timer again
          } else {
            ArmKeepalive();
          }
        }
      }
      if (remove) delete this;  // OnDone ran while the timer was pending
    });
  }

  bool ReadyToDelete() override {
    absl::MutexLock lock(&mu_);
    on_done_called_ = true;
    if (alarm_pending_) alarm_.Cancel();  // its callback deletes this reactor
    return !alarm_pending_;
  }

  // The next snapshot event: at most kSnapshotEventFrames frames and kMaxPageBytes, the last
  // one with snapshot_complete (then the listing is let go). A stream so slow that the changes
  // after the snapshot are no longer retained ends here, not after sending the rest.
  void WriteSnapshotPart() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (!tree_->ChangesSince(last_sent_).ok()) {
      snapshot_.reset();
      FinishLocked(FellBehind());
      return;
    }
    const Snapshot& snapshot = *snapshot_->snapshot;
    v1::WatchTreeEvent out;
    out.set_revision(snapshot.revision());
    *out.mutable_commit_time() = wire::ToTimestamp(snapshot.commit_time_ns());
    out.set_snapshot(true);
    size_t bytes = kSnapshotEventOverhead;
    const StreamView view{root_, caller_};
    snapshot_next_ = WalkListing(
        *snapshot_, caller_, snapshot_next_, kSnapshotEventFrames, [&](const FrameRecord& frame) {
          if (mirror_) {
            // Whole histories, a frame's in several parts when it does not fit one.
            return AppendSnapshotFrame(frame, view, kMaxPageBytes, &snapshot_sample_, &bytes, &out);
          }
          v1::FrameChange change;
          change.set_kind(v1::FrameChange::KIND_CREATED);
          wire::ToProto(frame, change.mutable_frame());
          const size_t field = FieldBytes(change.ByteSizeLong());
          if (out.changes_size() > 0 && bytes + field > kMaxPageBytes) return false;
          bytes += field;
          *out.add_changes() = std::move(change);
          return true;
        });
    if (snapshot_next_ >= snapshot_->order.size()) {
      out.set_snapshot_complete(true);
      snapshot_.reset();
    }
    WriteEvent(std::move(out));
  }

  // The event as sent to this watcher (only frames under root_); false if the snapshots it
  // needs were compacted meanwhile.
  bool Convert(const ChangeEvent& event, v1::WatchTreeEvent* out)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    absl::StatusOr<std::shared_ptr<const Snapshot>> after = tree_->SnapshotAt(event.revision);
    if (!after.ok()) return false;
    wire::ToProto(event, after->get(), out);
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
    if (mirror_) {
      // A copy made under the old prefixes would keep frames the caller may no longer read,
      // and lack those it now may: the mirror takes a fresh copy (client/mirror.h).
      v1::ErrorDetail detail;
      detail.set_revision(last_sent_);
      return WithDetail(absl::AbortedError("a mirror stream starts afresh "
                                           "under the new prefixes"),
                        detail);
    }
    caller_ = caller;  // its prefixes filter the events from now on
    return absl::OkStatus();
  }

  Caller caller_ ABSL_GUARDED_BY(mu_);
  int64_t last_sent_ ABSL_GUARDED_BY(mu_) = 0;
  // While the snapshot is being sent: its listing and where its next event starts (a mirror
  // stream: also the first sample of that frame's history not sent yet).
  std::shared_ptr<const Listing> snapshot_ ABSL_GUARDED_BY(mu_);
  size_t snapshot_next_ ABSL_GUARDED_BY(mu_) = 0;
  size_t snapshot_sample_ ABSL_GUARDED_BY(mu_) = 0;
  // Mirror streams (WatchTreeRequest.mirror).
  const bool mirror_;
  absl::Duration keepalive_ = absl::Seconds(1);
  bool progress_pending_ ABSL_GUARDED_BY(mu_) = false;  // revisions skipped since the last write
  bool keepalive_due_ ABSL_GUARDED_BY(mu_) = false;
  absl::Time last_write_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  bool alarm_pending_ ABSL_GUARDED_BY(mu_) = false;
  bool on_done_called_ ABSL_GUARDED_BY(mu_) = false;
  grpc::Alarm alarm_;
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
    FRAMETREE_ASSIGN_OR_RETURN(spec_, wire::FromProto(request.lookup(), "lookup"));
    if (!spec_.fixed_frame.empty()) {
      return InvalidField("lookup.fixed_frame", "", "time travel cannot be watched");
    }
    if (request.lookup().at_revision() != 0) {
      return InvalidField("lookup.at_revision", "", "a watch follows the newest revision");
    }
    if (request.has_min_interval()) {
      FRAMETREE_ASSIGN_OR_RETURN(TimeNs interval,
                                 wire::FromProto(request.min_interval(), "min_interval"));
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

grpc::ServerWriteReactor<v1::WatchTreeEvent>* StartTreeWatch(
    FrameTreeService* service, FrameTree* tree, WatchHub* hub,
    const grpc::CallbackServerContext& context, const v1::WatchTreeRequest& request,
    const absl::StatusOr<Caller>& caller) {
  return new TreeWatcher(service, tree, hub, context, request, caller);
}

grpc::ServerWriteReactor<grpc::ByteBuffer>* StartTransformWatch(
    FrameTreeService* service, FrameTree* tree, WatchHub* hub, SharedLookups* lookups,
    const grpc::CallbackServerContext& context, const v1::WatchTransformRequest& request,
    const absl::StatusOr<Caller>& caller) {
  return new TransformWatcher(service, tree, hub, lookups, context, request, caller);
}

}  // namespace frametree::server
