#include "client/client.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <random>
#include <thread>
#include <utility>

#include "absl/strings/cord.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/notification.h"
#include "frametree/core/status_macros.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "wire/frame_record.h"
#include "wire/packed.h"

namespace frametree {

// ------------------------------------------------------------------------------------- errors

std::optional<v1::ErrorDetail> GetErrorDetail(const absl::Status& status) {
  return wire::PayloadDetail(status);
}

const char* StatusCodeName(absl::StatusCode code) {
  switch (code) {
    case absl::StatusCode::kOk:
      return "OK";
    case absl::StatusCode::kCancelled:
      return "CANCELLED";
    case absl::StatusCode::kUnknown:
      return "UNKNOWN";
    case absl::StatusCode::kInvalidArgument:
      return "INVALID_ARGUMENT";
    case absl::StatusCode::kDeadlineExceeded:
      return "DEADLINE_EXCEEDED";
    case absl::StatusCode::kNotFound:
      return "NOT_FOUND";
    case absl::StatusCode::kAlreadyExists:
      return "ALREADY_EXISTS";
    case absl::StatusCode::kPermissionDenied:
      return "PERMISSION_DENIED";
    case absl::StatusCode::kResourceExhausted:
      return "RESOURCE_EXHAUSTED";
    case absl::StatusCode::kFailedPrecondition:
      return "FAILED_PRECONDITION";
    case absl::StatusCode::kAborted:
      return "ABORTED";
    case absl::StatusCode::kOutOfRange:
      return "OUT_OF_RANGE";
    case absl::StatusCode::kUnimplemented:
      return "UNIMPLEMENTED";
    case absl::StatusCode::kInternal:
      return "INTERNAL";
    case absl::StatusCode::kUnavailable:
      return "UNAVAILABLE";
    case absl::StatusCode::kDataLoss:
      return "DATA_LOSS";
    case absl::StatusCode::kUnauthenticated:
      return "UNAUTHENTICATED";
    default:
      return "UNKNOWN";
  }
}

// ------------------------------------------------------------------------------------- wire

namespace client {

void ToProto(const LookupQuery& query, v1::LookupRequest* out) {
  out->set_target_frame(query.target);
  out->set_source_frame(query.source);
  out->set_mode(ToProto(query.time.mode));
  if (query.time.mode == LookupTime::Mode::kAt) {
    *out->mutable_time() = ToTimestamp(query.time.time_ns);
  }
  if (!query.fixed_frame.empty()) {
    out->set_fixed_frame(query.fixed_frame);
    *out->mutable_source_time() = ToTimestamp(query.source_time_ns);
  }
  out->set_interpolation(ToProto(query.interpolation));
  out->set_include_path(query.include_path);
}

absl::Status ToProto(const ComposeTerm& term, v1::ComposeTerm* out) {
  out->set_invert(term.invert);
  if (const auto* X = std::get_if<RigidTransform>(&term.term)) {
    ToProto(*X, out->mutable_transform());
  } else {
    ToProto(std::get<LookupQuery>(term.term), out->mutable_lookup());
  }
  return absl::OkStatus();
}

absl::StatusOr<FrameInfo> FromProto(const v1::Frame& frame) {
  FrameInfo info;
  info.name = frame.name();
  info.parent = frame.parent();
  info.kind = wire::FrameKindFromProto(frame.kind());
  if (frame.has_pose()) {
    FRAMETREE_ASSIGN_OR_RETURN(info.X_PC, FromProto(frame.pose()));
  }
  if (frame.has_newest_stamp()) info.newest_stamp_ns = FromTimestamp(frame.newest_stamp());
  if (frame.has_oldest_stamp()) info.oldest_stamp_ns = FromTimestamp(frame.oldest_stamp());
  info.sample_count = frame.sample_count();
  if (frame.has_time_to_live()) info.ttl_ns = wire::FromDuration(frame.time_to_live());
  if (frame.has_history_window() || frame.max_samples() > 0) {
    HistoryLimits limits;
    if (frame.has_history_window()) limits.window_ns = wire::FromDuration(frame.history_window());
    if (frame.max_samples() > 0) limits.max_samples = frame.max_samples();
    info.history = limits;
  }
  info.authority = frame.authority();
  info.modified_revision = frame.modified_revision();
  info.depth = frame.depth();
  info.child_count = frame.child_count();
  return info;
}

}  // namespace client

// ------------------------------------------------------------------------------------- client

namespace {

// A wait of `base` spread by ±jitter (a fraction).
absl::Duration Jittered(absl::Duration base, double jitter) {
  thread_local std::minstd_rand rng{std::random_device{}()};
  if (jitter <= 0) return base;
  std::uniform_real_distribution<double> spread(1.0 - jitter, 1.0 + jitter);
  return base * spread(rng);
}

// Every call's context: its deadline and the bearer token, if any.
void Prepare(grpc::ClientContext& context, absl::Time deadline, const std::string& token) {
  if (deadline != absl::InfiniteFuture()) context.set_deadline(absl::ToChronoTime(deadline));
  if (!token.empty()) context.AddMetadata("authorization", absl::StrCat("Bearer ", token));
}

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

}  // namespace

Client::Client(std::shared_ptr<grpc::Channel> channel, const ClientOptions& options)
    : channel_(std::move(channel)), stub_(v1::FrameTree::NewStub(channel_)), options_(options) {}

absl::StatusOr<std::unique_ptr<Client>> Client::Connect(const std::string& address,
                                                        const ClientOptions& options) {
  if (address.empty()) return absl::InvalidArgumentError("empty server address");
  return FromChannel(client::MakeChannel(address, options.channel), options);
}

std::unique_ptr<Client> Client::FromChannel(std::shared_ptr<grpc::Channel> channel,
                                            const ClientOptions& options) {
  return std::unique_ptr<Client>(new Client(std::move(channel), options));
}

absl::Time Client::DeadlineOf(const CallOptions& call) const {
  if (call.deadline) return *call.deadline;
  return absl::Now() + call.timeout.value_or(options_.default_timeout);
}

absl::Status Client::Call(const CallOptions& call, bool retry,
                          const std::function<grpc::Status(grpc::ClientContext&)>& attempt) {
  const absl::Time deadline = DeadlineOf(call);
  const RetryPolicy& policy = options_.retry;
  absl::Duration backoff = policy.initial_backoff;
  for (int n = 1;; ++n) {
    grpc::ClientContext context;
    Prepare(context, deadline, options_.token);
    const grpc::Status status = attempt(context);
    if (status.ok()) return absl::OkStatus();
    absl::Status error = FromGrpcStatus(status);
    // A call of this library is never cancelled by its caller: CANCELLED comes from the
    // server, which drops calls that arrive while it shuts down. Both are retried (reads).
    const bool retryable = status.error_code() == grpc::StatusCode::UNAVAILABLE ||
                           status.error_code() == grpc::StatusCode::CANCELLED;
    if (!retry || !retryable || (policy.max_attempts > 0 && n >= policy.max_attempts)) {
      return error;
    }
    const absl::Duration wait = Jittered(backoff, policy.jitter);
    if (absl::Now() + wait >= deadline) return error;
    absl::SleepFor(wait);
    backoff = std::min(backoff * policy.multiplier, policy.max_backoff);
  }
}

// --- writes

absl::StatusOr<WriteResult> Client::PutFrames(const WriteBatch& batch, const CallOptions& call) {
  v1::PutFramesRequest request;
  FRAMETREE_RETURN_IF_ERROR(client::ToProto(batch, &request));
  if (request.authority().empty()) request.set_authority(options_.authority);
  v1::PutFramesResponse response;
  FRAMETREE_RETURN_IF_ERROR(Call(call, /*retry=*/false, [&](grpc::ClientContext& context) {
    return stub_->PutFrames(&context, request, &response);
  }));
  return WriteResult{response.revision(), client::FromTimestamp(response.commit_time())};
}

absl::StatusOr<WriteResult> Client::PutStatic(const std::string& name, const std::string& parent,
                                              const RigidTransform& X_PC, const CallOptions& call) {
  WriteBatch batch;
  PutFrame put;
  put.name = name;
  put.parent = parent;
  put.kind = FrameKind::kStatic;
  put.poses.push_back(PoseInput{std::nullopt, X_PC});
  batch.ops.push_back(std::move(put));
  return PutFrames(batch, call);
}

absl::StatusOr<WriteResult> Client::PutSample(const std::string& name, const std::string& parent,
                                              const RigidTransform& X_PC,
                                              std::optional<TimeNs> stamp_ns,
                                              const CallOptions& call) {
  WriteBatch batch;
  PutFrame put;
  put.name = name;
  put.parent = parent;
  put.kind = FrameKind::kDynamic;
  put.poses.push_back(PoseInput{stamp_ns, X_PC});
  batch.ops.push_back(std::move(put));
  return PutFrames(batch, call);
}

absl::StatusOr<DeleteResult> Client::DeleteFrames(const std::vector<std::string>& names,
                                                  bool recursive,
                                                  std::optional<int64_t> expected_revision,
                                                  const CallOptions& call) {
  v1::DeleteFramesRequest request;
  for (const std::string& name : names) request.add_names(name);
  request.set_recursive(recursive);
  if (expected_revision) request.mutable_expected_revision()->set_value(*expected_revision);
  request.set_authority(options_.authority);
  v1::DeleteFramesResponse response;
  FRAMETREE_RETURN_IF_ERROR(Call(call, /*retry=*/false, [&](grpc::ClientContext& context) {
    return stub_->DeleteFrames(&context, request, &response);
  }));
  return DeleteResult{response.revision(), std::vector<std::string>(response.deleted().begin(),
                                                                    response.deleted().end())};
}

// --- reads

absl::StatusOr<FrameList> Client::ListFrames(const std::string& root, int64_t at_revision,
                                             const CallOptions& call) {
  v1::ListFramesRequest request;
  request.set_root(root);
  request.set_at_revision(at_revision);
  v1::ListFramesResponse response;
  FRAMETREE_RETURN_IF_ERROR(Call(call, /*retry=*/true, [&](grpc::ClientContext& context) {
    return stub_->ListFrames(&context, request, &response);
  }));
  FrameList out;
  out.revision = response.revision();
  for (const v1::Frame& frame : response.frames()) {
    FRAMETREE_ASSIGN_OR_RETURN(FrameInfo info, client::FromProto(frame));
    out.frames.push_back(std::move(info));
  }
  return out;
}

absl::StatusOr<FrameAt> Client::GetFrame(const std::string& name, int64_t at_revision,
                                         const CallOptions& call) {
  v1::GetFrameRequest request;
  request.set_name(name);
  request.set_at_revision(at_revision);
  v1::GetFrameResponse response;
  FRAMETREE_RETURN_IF_ERROR(Call(call, /*retry=*/true, [&](grpc::ClientContext& context) {
    return stub_->GetFrame(&context, request, &response);
  }));
  FrameAt out;
  out.revision = response.revision();
  FRAMETREE_ASSIGN_OR_RETURN(out.frame, client::FromProto(response.frame()));
  return out;
}

absl::StatusOr<LookupResult> Client::Lookup(const std::string& target, const std::string& source,
                                            const LookupTime& time, const CallOptions& call) {
  LookupQuery query;
  query.target = target;
  query.source = source;
  query.time = time;
  return Lookup(query, 0, call);
}

absl::StatusOr<LookupResult> Client::Lookup(const LookupQuery& query, int64_t at_revision,
                                            const CallOptions& call) {
  v1::LookupRequest request;
  client::ToProto(query, &request);
  request.set_at_revision(at_revision);
  v1::LookupResponse response;
  FRAMETREE_RETURN_IF_ERROR(Call(call, /*retry=*/true, [&](grpc::ClientContext& context) {
    return stub_->Lookup(&context, request, &response);
  }));
  return client::FromProto(response);
}

absl::StatusOr<LookupBatchResult> Client::LookupBatch(const std::vector<LookupQuery>& queries,
                                                      int64_t at_revision,
                                                      const CallOptions& call) {
  v1::LookupBatchRequest request;
  for (const LookupQuery& query : queries) client::ToProto(query, request.add_lookups());
  request.set_at_revision(at_revision);
  v1::LookupBatchResponse response;
  FRAMETREE_RETURN_IF_ERROR(Call(call, /*retry=*/true, [&](grpc::ClientContext& context) {
    return stub_->LookupBatch(&context, request, &response);
  }));
  LookupBatchResult out;
  out.revision = response.revision();
  for (const v1::LookupResult& result : response.results()) {
    if (result.has_response()) {
      out.results.push_back(client::FromProto(result.response()));
    } else {
      out.results.push_back(wire::StatusOf(result.error()));
    }
  }
  return out;
}

absl::StatusOr<TransformResult> Client::Compose(const std::vector<ComposeTerm>& terms,
                                                int64_t at_revision, const CallOptions& call) {
  v1::ComposeRequest request;
  for (const ComposeTerm& term : terms) {
    FRAMETREE_RETURN_IF_ERROR(client::ToProto(term, request.add_terms()));
  }
  request.set_at_revision(at_revision);
  v1::ComposeResponse response;
  FRAMETREE_RETURN_IF_ERROR(Call(call, /*retry=*/true, [&](grpc::ClientContext& context) {
    return stub_->Compose(&context, request, &response);
  }));
  TransformResult out;
  FRAMETREE_ASSIGN_OR_RETURN(out.X, client::FromProto(response.transform()));
  out.revision = response.revision();
  return out;
}

absl::StatusOr<ApplyResult> Client::Apply(const ComposeTerm& X_AB,
                                          const std::vector<Vector3>& points_B,
                                          const std::vector<Vector3>& vectors_B,
                                          const std::vector<RigidTransform>& poses_B,
                                          int64_t at_revision, const CallOptions& call) {
  v1::ApplyRequest request;
  FRAMETREE_RETURN_IF_ERROR(client::ToProto(X_AB, request.mutable_transform()));
  wire::AppendTriples(points_B, request.mutable_points());
  wire::AppendTriples(vectors_B, request.mutable_vectors());
  for (const RigidTransform& X : poses_B) client::ToProto(X, request.add_poses());
  request.set_at_revision(at_revision);
  v1::ApplyResponse response;
  FRAMETREE_RETURN_IF_ERROR(Call(call, /*retry=*/true, [&](grpc::ClientContext& context) {
    return stub_->Apply(&context, request, &response);
  }));
  if (response.points_size() != request.points_size() ||
      response.vectors_size() != request.vectors_size() ||
      response.poses_size() != request.poses_size()) {
    return absl::InternalError("the server answered a different number of points than sent");
  }
  ApplyResult out;
  FRAMETREE_ASSIGN_OR_RETURN(out.X_AB, client::FromProto(response.transform()));
  out.points_A = wire::Triples(response.points());
  out.vectors_A = wire::Triples(response.vectors());
  for (const v1::Transform& pose : response.poses()) {
    FRAMETREE_ASSIGN_OR_RETURN(RigidTransform X_AC, client::FromProto(pose));
    out.poses_A.push_back(X_AC);
  }
  out.revision = response.revision();
  return out;
}

absl::StatusOr<ServerStats> Client::GetStats(const CallOptions& call) {
  v1::GetStatsResponse response;
  FRAMETREE_RETURN_IF_ERROR(Call(call, /*retry=*/true, [&](grpc::ClientContext& context) {
    return stub_->GetStats(&context, v1::GetStatsRequest(), &response);
  }));
  ServerStats out;
  out.revision = response.revision();
  out.frames = response.frames();
  out.samples = response.samples();
  out.oldest_retained_revision = response.oldest_retained_revision();
  out.retained_revisions = response.retained_revisions();
  out.watchers = response.watchers();
  for (const v1::MethodStats& m : response.methods()) {
    out.methods.push_back(MethodStats{m.method(), m.calls(), m.errors()});
  }
  out.start_time_ns = client::FromTimestamp(response.start_time());
  return out;
}

absl::StatusOr<std::string> Client::Health(const std::string& service, const CallOptions& call) {
  auto stub = grpc::health::v1::Health::NewStub(channel_);
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  // Not retried: a health check reports the state of this moment.
  FRAMETREE_RETURN_IF_ERROR(Call(call, /*retry=*/false, [&](grpc::ClientContext& context) {
    return stub->Check(&context, request, &response);
  }));
  return grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
}

// ------------------------------------------------------------------------------------- watches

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
    Prepare(context, deadline, *st.token);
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
    const absl::Time wake_at = std::min(absl::Now() + Jittered(backoff, policy.jitter), deadline);
    backoff = std::min(backoff * policy.multiplier, policy.max_backoff);
    absl::MutexLock lock(st.mu);
    while (!*st.cancelled && absl::Now() < wake_at) {
      st.wake->WaitWithDeadline(st.mu, wake_at);
    }
  }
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
    StreamFn stream = [&](grpc::ClientContext& context) {
      v1::WatchTreeRequest request;
      request.set_root(options.root);
      const int64_t last = st->last_revision.load();
      request.set_start_after_revision(want_snapshot ? 0 : last);
      std::unique_ptr<grpc::ClientReader<v1::WatchTreeEvent>> reader =
          stub_->WatchTree(&context, request);
      v1::WatchTreeEvent received;
      bool progressed = false;
      while (reader->Read(&received)) {
        // Drop anything already delivered (a server resending after a resume).
        if (!(received.snapshot() && want_snapshot) &&
            received.revision() <= st->last_revision.load()) {
          continue;
        }
        absl::StatusOr<TreeEvent> event = FromProto(received);
        if (!event.ok()) {
          context.TryCancel();
          reader->Finish().ok();
          StreamOutcome out;
          out.kind = StreamOutcome::kFailed;
          out.status = event.status();
          return out;
        }
        want_snapshot = false;
        st->last_revision = event->revision;
        progressed = true;
        if (!on_event(*event)) {
          context.TryCancel();
          reader->Finish().ok();
          StreamOutcome out;
          out.kind = StreamOutcome::kStopped;
          return out;
        }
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
