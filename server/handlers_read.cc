// The read handlers: ListFrames, GetFrame, Lookup, LookupBatch, Compose, Apply. Each runs on
// one snapshot (ReadAt) and answers from it.
#include <cmath>
#include <memory>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "frametree/core/packed_points.h"
#include "frametree/core/status_macros.h"
#include "server/errors.h"
#include "server/overflow.h"
#include "server/request_auth.h"
#include "server/run_lookup.h"
#include "server/service.h"
#include "wire/frame_record.h"
#include "wire/lookup.h"
#include "wire/packed.h"
#include "wire/transform.h"

namespace frametree::server {
namespace {

// An error about the frame a request field names, with both in its detail.
absl::Status FrameError(const absl::Status& status, absl::string_view frame,
                        absl::string_view field) {
  v1::ErrorDetail detail;
  detail.set_frame(std::string(frame));
  detail.set_field(std::string(field));
  return WithDetail(status, detail);
}

// X_AB applied to the request's points, vectors and poses, into the response; OUT_OF_RANGE
// naming the first result that overflows double.
absl::Status ApplyTo(const RigidTransform& X_AB, const v1::ApplyRequest& request,
                     const std::vector<RigidTransform>& poses_B, v1::ApplyResponse* response) {
  response->mutable_points()->Resize(request.points_size(), 0.0);
  TransformPackedPoints(
      X_AB, absl::MakeConstSpan(request.points().data(), request.points_size()),
      absl::MakeSpan(response->mutable_points()->mutable_data(), response->points_size()));
  response->mutable_vectors()->Resize(request.vectors_size(), 0.0);
  RotatePackedVectors(
      X_AB, absl::MakeConstSpan(request.vectors().data(), request.vectors_size()),
      absl::MakeSpan(response->mutable_vectors()->mutable_data(), response->vectors_size()));
  for (const auto& [values, name, what] :
       {std::tuple{&response->points(), "points", "X_AB applied to the point"},
        std::tuple{&response->vectors(), "vectors", "R_AB applied to the vector"}}) {
    for (int i = 0; i < values->size(); ++i) {
      if (!std::isfinite((*values)[i]))
        return ResultOverflow(absl::StrCat(name, "[", i, "]"), what);
    }
  }
  for (size_t i = 0; i < poses_B.size(); ++i) {
    const RigidTransform X_AC = X_AB * poses_B[i];
    if (!IsFinite(X_AC)) return ResultOverflow(absl::StrCat("poses[", i, "]"), "X_AB * X_BC");
    wire::ToProto(X_AC, response->add_poses());
  }
  return absl::OkStatus();
}

}  // namespace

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
                  wire::SortParentsFirst(*frames);
                  response->set_revision(snapshot.revision());
                  // A caller limited to prefixes sees only the frames it may read.
                  for (const FrameRecord& frame : *frames) {
                    if (caller.MayRead(frame.name)) wire::ToProto(frame, response->add_frames());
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
                  wire::ToProto(*frame, response->mutable_frame());
                  return absl::OkStatus();
                });
}

grpc::ServerUnaryReactor* FrameTreeService::Lookup(grpc::CallbackServerContext* context,
                                                   const v1::LookupRequest* request,
                                                   v1::LookupResponse* response) {
  absl::StatusOr<Caller> caller = Authorize(*context, Method::kLookup);
  if (!caller.ok()) return Finish(context, Method::kLookup, caller.status());
  absl::StatusOr<wire::LookupSpec> spec = wire::FromProto(*request, "");
  if (!spec.ok()) return Finish(context, Method::kLookup, spec.status());
  if (absl::Status s = CheckLookup(*caller, *request, ""); !s.ok()) {
    return Finish(context, Method::kLookup, s);
  }
  return ReadAt(
      context, Method::kLookup, request->at_revision(),
      [response, spec = *std::move(spec), caller = *std::move(caller)](const Snapshot& snapshot) {
        absl::StatusOr<LookupResult> result = RunLookup(snapshot, spec);
        if (!result.ok()) return RedactError(caller, result.status());
        wire::ToProto(*result, response);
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
          absl::StatusOr<wire::LookupSpec> spec =
              wire::FromProto(request->lookups(i), absl::StrCat("lookups[", i, "]"));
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
            wire::ToProto(*result, out->mutable_response());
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
      FRAMETREE_ASSIGN_OR_RETURN(
          X, wire::FromProto(term.transform(), absl::StrCat(field, ".transform")));
      break;
    }
    case v1::ComposeTerm::kLookup: {
      FRAMETREE_ASSIGN_OR_RETURN(wire::LookupSpec spec,
                                 wire::FromProto(term.lookup(), absl::StrCat(field, ".lookup")));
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
                  wire::ToProto(X.Normalized(), response->mutable_transform());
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
  if (absl::Status s = wire::CheckApplyArrays(*request); !s.ok()) return fail(s);
  return ReadAt(context, Method::kApply, request->at_revision(),
                [this, request, response,
                 caller = *std::move(caller)](const Snapshot& snapshot) -> absl::Status {
                  absl::StatusOr<RigidTransform> term =
                      EvaluateTerm(snapshot, request->transform(), "transform");
                  if (!term.ok()) return RedactError(caller, term.status());
                  const RigidTransform X_AB = *term;
                  FRAMETREE_ASSIGN_OR_RETURN(const std::vector<RigidTransform> poses,
                                             wire::PosesFromProto(*request));
                  FRAMETREE_RETURN_IF_ERROR(ApplyTo(X_AB, *request, poses, response));
                  wire::ToProto(X_AB, response->mutable_transform());
                  response->set_revision(snapshot.revision());
                  return absl::OkStatus();
                });
}

}  // namespace frametree::server
