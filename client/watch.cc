// The client's watches: one thread per watch runs the stream, reconnects with backoff after
// UNAVAILABLE and resumes without gap or duplicate (client/client.h, Client::WatchTree).
#include <algorithm>
#include <atomic>
#include <iterator>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "client/call_context.h"
#include "client/client.h"
#include "frametree/core/status_macros.h"
#include "wire/error_detail.h"
#include "wire/metadata.h"
#include "wire/time.h"

namespace frametree {

struct Watch::State {
  absl::Mutex mu;
  absl::CondVar wake;  // Cancel() interrupts a backoff wait
  bool cancelled ABSL_GUARDED_BY(mu) = false;
  grpc::ClientContext* context ABSL_GUARDED_BY(mu) = nullptr;
  std::atomic<int64_t> last_revision{0};
  absl::Status final_status;  // written by the thread before it ends
  absl::Mutex join_mu;
  std::thread thread ABSL_GUARDED_BY(join_mu);
};

Watch::~Watch() {
  Cancel();
  Wait().IgnoreError();
}

void Watch::Cancel() {
  absl::MutexLock lock(&state_->mu);
  state_->cancelled = true;
  if (state_->context != nullptr) state_->context->TryCancel();
  state_->wake.SignalAll();
}

absl::Status Watch::Wait() {
  absl::MutexLock lock(&state_->join_mu);
  if (state_->thread.joinable()) state_->thread.join();
  return state_->final_status;
}

int64_t Watch::last_revision() const { return state_->last_revision.load(); }

namespace {

absl::StatusOr<TreeEvent> FromProto(const v1::WatchTreeEvent& in) {
  TreeEvent out;
  out.revision = in.revision();
  out.commit_time_ns = client::FromTimestamp(in.commit_time());
  out.authority = in.authority();
  out.snapshot = in.snapshot();
  for (const v1::FrameChange& c : in.changes()) {
    TreeChange change;
    change.kind = static_cast<TreeChangeKind>(c.kind());
    FRAMETREE_ASSIGN_OR_RETURN(change.frame, client::FromProto(c.frame()));
    for (const v1::Sample& s : c.samples()) {
      FRAMETREE_ASSIGN_OR_RETURN(RigidTransform X_PC, client::FromProto(s.pose()));
      change.samples.push_back(Sample{client::FromTimestamp(s.stamp()), X_PC});
    }
    out.changes.push_back(std::move(change));
  }
  return out;
}

// What one stream attempt ended with.
struct StreamOutcome {
  enum Kind {
    kStopped,   // the callback returned false
    kBroken,    // reconnect with backoff (UNAVAILABLE)
    kRetryNow,  // reconnect at once (e.g. resync with a snapshot)
    kFailed,    // end the watch with `status`
  };
  Kind kind = kBroken;
  absl::Status status;
  bool progressed = false;  // delivered at least one event
};

using StreamFn = std::function<StreamOutcome(grpc::ClientContext&)>;

// The fields of Watch::State the reconnect loop uses.
struct LoopState {
  absl::Mutex* mu;
  absl::CondVar* wake;
  bool* cancelled;
  grpc::ClientContext** context;
  const std::string* token;
};

absl::Status RunWatchLoop(const LoopState& st, const WatchOptions& options, absl::Time deadline,
                          const StreamFn& stream) {
  const RetryPolicy& policy = options.reconnect;
  absl::Duration backoff = policy.initial_backoff;
  int failures = 0;
  while (true) {
    grpc::ClientContext context;
    client::Prepare(context, deadline, *st.token);
    {
      absl::MutexLock lock(st.mu);
      if (*st.cancelled) return absl::CancelledError("watch cancelled");
      *st.context = &context;
    }
    StreamOutcome outcome = stream(context);
    bool cancelled = false;
    {
      absl::MutexLock lock(st.mu);
      *st.context = nullptr;
      cancelled = *st.cancelled;
    }
    if (outcome.kind == StreamOutcome::kStopped) return absl::OkStatus();
    if (cancelled) return absl::CancelledError("watch cancelled");
    if (outcome.kind == StreamOutcome::kFailed) return outcome.status;
    if (absl::Now() >= deadline) {
      return absl::DeadlineExceededError(
          absl::StrCat("watch deadline exceeded (last error: ", outcome.status.message(), ")"));
    }
    if (outcome.progressed) {
      failures = 0;
      backoff = policy.initial_backoff;
    }
    if (outcome.kind == StreamOutcome::kRetryNow) continue;
    ++failures;
    if (policy.max_attempts > 0 && failures >= policy.max_attempts) return outcome.status;
    if (options.on_disconnect) options.on_disconnect(outcome.status);
    const absl::Time wake_at =
        std::min(absl::Now() + client::Jittered(backoff, policy.jitter), deadline);
    backoff = std::min(backoff * policy.multiplier, policy.max_backoff);
    absl::MutexLock lock(st.mu);
    while (!*st.cancelled && absl::Now() < wake_at) {
      st.wake->WaitWithDeadline(st.mu, wake_at);
    }
  }
}

// The callback asked to stop: ends the call.
template <typename Reader>
StreamOutcome Stopped(grpc::ClientContext& context, Reader& reader) {
  context.TryCancel();
  reader.Finish().ok();
  StreamOutcome out;
  out.kind = StreamOutcome::kStopped;
  return out;
}

// Classifies the end of a stream attempt.
StreamOutcome Ended(const grpc::Status& status, bool progressed) {
  StreamOutcome out;
  out.progressed = progressed;
  out.status = FromGrpcStatus(status);
  if (status.ok()) {
    out.kind = StreamOutcome::kBroken;  // the server never ends a watch with OK: reconnect
    out.status = absl::UnavailableError("the server ended the watch stream");
  } else if (status.error_code() == grpc::StatusCode::UNAVAILABLE ||
             status.error_code() == grpc::StatusCode::CANCELLED) {
    // CANCELLED not asked for by us (the loop checks that first): a server stopping cancels
    // the calls still running after its grace period. Resuming is safe either way.
    out.kind = StreamOutcome::kBroken;
  } else {
    out.kind = StreamOutcome::kFailed;
  }
  return out;
}

}  // namespace

std::unique_ptr<Watch> Client::WatchTree(const WatchTreeOptions& options,
                                         std::function<bool(const TreeEvent&)> on_event) {
  std::unique_ptr<Watch> watch(new Watch());
  watch->state_ = std::make_shared<Watch::State>();
  Watch::State* st = watch->state_.get();
  st->last_revision = options.start_after_revision;
  const absl::Time deadline =
      options.watch.call.deadline
          ? *options.watch.call.deadline
          : (options.watch.call.timeout ? absl::Now() + *options.watch.call.timeout
                                        : absl::InfiniteFuture());
  absl::MutexLock lock(&st->join_mu);
  st->thread = std::thread([this, st, options, deadline, on_event = std::move(on_event)] {
    // Resume point: every revision > resume_after is still to be delivered. 0 with
    // want_snapshot: a snapshot first.
    bool want_snapshot = options.start_after_revision == 0;
    // Hands one event to the callback; false if it asked to stop.
    auto deliver = [&](const TreeEvent& event) {
      want_snapshot = false;
      st->last_revision = event.revision;
      return on_event(event);
    };
    StreamFn stream = [&](grpc::ClientContext& context) {
      v1::WatchTreeRequest request;
      request.set_root(options.root);
      const int64_t last = st->last_revision.load();
      request.set_start_after_revision(want_snapshot ? 0 : last);
      std::unique_ptr<grpc::ClientReader<v1::WatchTreeEvent>> reader =
          stub_->WatchTree(&context, request);
      v1::WatchTreeEvent received;
      bool progressed = false;
      // A snapshot comes in parts (events of one revision, the last with snapshot_complete):
      // they are gathered here and delivered as one event; a stream that breaks before the
      // last part starts the snapshot again.
      std::optional<TreeEvent> snapshot;
      while (reader->Read(&received)) {
        // Drop anything already delivered (a server resending after a resume).
        if (!(received.snapshot() && want_snapshot) &&
            received.revision() <= st->last_revision.load()) {
          continue;
        }
        absl::StatusOr<TreeEvent> event = FromProto(received);
        if (event.ok() && received.snapshot() && snapshot &&
            event->revision != snapshot->revision) {
          event = absl::InternalError(absl::StrCat("WatchTree: a snapshot part of revision ",
                                                   event->revision, " followed parts of revision ",
                                                   snapshot->revision));
        }
        if (!event.ok()) {
          context.TryCancel();
          reader->Finish().ok();
          StreamOutcome out;
          out.kind = StreamOutcome::kFailed;
          out.status = event.status();
          return out;
        }
        if (received.snapshot()) {
          if (!snapshot) {
            snapshot = *std::move(event);
          } else {
            std::move(event->changes.begin(), event->changes.end(),
                      std::back_inserter(snapshot->changes));
          }
          // A server older than snapshot_complete says nothing of parts in its initial
          // metadata and sends its snapshot as one event.
          if (!received.snapshot_complete() &&
              context.GetServerInitialMetadata().count(wire::kSnapshotPartsMetadata) > 0) {
            continue;
          }
          event = *std::move(snapshot);
          snapshot.reset();
        } else if (snapshot) {
          progressed = true;
          if (!deliver(*snapshot)) return Stopped(context, *reader);
          snapshot.reset();
        }
        progressed = true;
        if (!deliver(*event)) return Stopped(context, *reader);
      }
      const grpc::Status status = reader->Finish();
      StreamOutcome out = Ended(status, progressed);
      if (status.error_code() == grpc::StatusCode::OUT_OF_RANGE &&
          options.watch.resync_with_snapshot && !want_snapshot) {
        want_snapshot = true;  // history lost: start again from a snapshot of the tree
        out.kind = StreamOutcome::kRetryNow;
      }
      return out;
    };
    st->final_status =
        RunWatchLoop(LoopState{&st->mu, &st->wake, &st->cancelled, &st->context, &options_.token},
                     options.watch, deadline, stream);
  });
  return watch;
}

std::unique_ptr<Watch> Client::WatchTransform(const std::string& target, const std::string& source,
                                              const WatchTransformOptions& options,
                                              std::function<bool(const TransformEvent&)> on_event) {
  std::unique_ptr<Watch> watch(new Watch());
  watch->state_ = std::make_shared<Watch::State>();
  Watch::State* st = watch->state_.get();
  const absl::Time deadline =
      options.watch.call.deadline
          ? *options.watch.call.deadline
          : (options.watch.call.timeout ? absl::Now() + *options.watch.call.timeout
                                        : absl::InfiniteFuture());
  v1::WatchTransformRequest request;
  LookupQuery query;
  query.target = target;
  query.source = source;
  query.time.mode = options.mode;
  query.interpolation = options.interpolation;
  client::ToProto(query, request.mutable_lookup());
  if (options.min_interval > absl::ZeroDuration()) {
    *request.mutable_min_interval() =
        wire::ToDuration(absl::ToInt64Nanoseconds(options.min_interval));
  }
  request.set_deadband_angle_rad(options.deadband_angle_rad);
  request.set_deadband_distance_m(options.deadband_distance_m);
  absl::MutexLock lock(&st->join_mu);
  st->thread = std::thread([this, st, options, deadline, request, on_event = std::move(on_event)] {
    bool delivered_any = false;
    StreamFn stream = [&](grpc::ClientContext& context) {
      std::unique_ptr<grpc::ClientReader<v1::WatchTransformEvent>> reader =
          stub_->WatchTransform(&context, request);
      v1::WatchTransformEvent received;
      bool progressed = false;
      while (reader->Read(&received)) {
        TransformEvent event;
        if (received.has_value()) {
          event.revision = received.value().revision();
          event.value = client::FromProto(received.value());
        } else {
          event.revision = received.error().revision();
          event.value = wire::StatusOf(received.error());
        }
        // After a reconnect the server first sends the current value: already delivered when
        // no revision came in between.
        if (delivered_any && event.revision <= st->last_revision.load()) continue;
        delivered_any = true;
        st->last_revision = event.revision;
        progressed = true;
        if (!on_event(event)) {
          context.TryCancel();
          reader->Finish().ok();
          StreamOutcome out;
          out.kind = StreamOutcome::kStopped;
          return out;
        }
      }
      return Ended(reader->Finish(), progressed);
    };
    st->final_status =
        RunWatchLoop(LoopState{&st->mu, &st->wake, &st->cancelled, &st->context, &options_.token},
                     options.watch, deadline, stream);
  });
  return watch;
}

}  // namespace frametree
