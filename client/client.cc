#include "client/client.h"

#include <algorithm>
#include <utility>

#include "absl/strings/cord.h"
#include "absl/strings/str_cat.h"
#include "client/call_context.h"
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
    client::Prepare(context, deadline, options_.token);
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
    const absl::Duration wait = client::Jittered(backoff, policy.jitter);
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
  request.set_page_size(kListPageSize);
  FrameList out;
  // A listing whose token expired between pages (the server let it go and no longer retains
  // its revision) starts again, once: at the newest revision, the listing is consistent again.
  for (int attempt = 0;; ++attempt) {
    request.clear_page_token();
    out.frames.clear();
    absl::Status status;
    do {
      v1::ListFramesResponse response;
      status = Call(call, /*retry=*/true, [&](grpc::ClientContext& context) {
        return stub_->ListFrames(&context, request, &response);
      });
      if (!status.ok()) break;
      if (request.page_token().empty()) {
        out.revision = response.revision();
        out.frames.reserve(static_cast<size_t>(std::max<int64_t>(response.total_size(), 0)));
      }
      for (const v1::Frame& frame : response.frames()) {
        FRAMETREE_ASSIGN_OR_RETURN(FrameInfo info, client::FromProto(frame));
        out.frames.push_back(std::move(info));
      }
      request.set_page_token(response.next_page_token());
    } while (!request.page_token().empty());
    if (status.ok()) return out;
    const std::optional<v1::ErrorDetail> detail = GetErrorDetail(status);
    const bool expired = status.code() == absl::StatusCode::kInvalidArgument && detail &&
                         detail->field() == "page_token" && !request.page_token().empty();
    if (!expired || attempt > 0 || at_revision != 0) return status;
  }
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

}  // namespace frametree
