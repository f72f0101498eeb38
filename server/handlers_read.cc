// The read handlers: ListFrames, GetFrame, Lookup, LookupBatch, Compose, Apply, each run on one
// snapshot (ReadAt), and GetStats.
#include <memory>
#include <string>
#include <type_traits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "server/errors.h"
#include "server/get_frame.h"
#include "server/list_frames.h"
#include "server/request_auth.h"
#include "server/run_apply.h"
#include "server/run_compose.h"
#include "server/run_lookup_batch.h"
#include "server/service.h"
#include "server/stats.h"
#include "server/watch_hub.h"
#include "wire/lookup.h"
#include "wire/run_lookup.h"

namespace frametree::server {

template <typename Read>
grpc::ServerUnaryReactor* FrameTreeService::ReadAt(
    grpc::CallbackServerContext* context, Method method, int64_t revision, Read read,
    std::function<absl::Status(const absl::Status&)> snapshot_error) {
  auto run = [this, revision, read = std::move(read),
              snapshot_error = std::move(snapshot_error)]() -> absl::Status {
    absl::StatusOr<std::shared_ptr<const Snapshot>> snapshot = SnapshotFor(revision);
    if (!snapshot.ok()) {
      return snapshot_error ? snapshot_error(snapshot.status()) : snapshot.status();
    }
    // A read that keeps the snapshot (a listing) takes the pointer.
    if constexpr (std::is_invocable_v<Read, std::shared_ptr<const Snapshot>>) {
      return read(*std::move(snapshot));
    } else {
      return read(**snapshot);
    }
  };
  // A replica asked for a revision another replica committed, which may still be on its way.
  if (waiters_ == nullptr || revision <= tree_->revision()) {
    return Finish(context, method, run());
  }
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const absl::Time deadline = absl::Now() + options_.replica_read_wait;
  waiters_->RunAt(revision, deadline,
                  [this, reactor, method, revision, deadline, run = std::move(run)]() mutable {
                    const absl::Status status = RunParkedRead(revision, deadline, run);
                    Count(method, status.ok());
                    reactor->Finish(ToGrpcStatus(status));
                  });
  return reactor;
}

absl::Status FrameTreeService::RunParkedRead(int64_t revision, absl::Time deadline,
                                             absl::FunctionRef<absl::Status()> run) const {
  if (revision > tree_->revision() && shutting_down_.load()) {
    // Parked reads are answered at once when the server goes down: say so, with a code that
    // tells the client to try another replica.
    return absl::UnavailableError(
        absl::StrCat("at_revision: revision ", revision,
                     " is not applied on this replica yet and the server is shutting down; "
                     "retry on another replica"));
  }
  absl::Status status = run();
  if (status.ok() || revision <= tree_->revision() || absl::Now() < deadline ||
      options_.replica_read_wait <= absl::ZeroDuration()) {
    return status;
  }
  absl::Status waited(status.code(), absl::StrCat(status.message(), "; this replica waited ",
                                                  absl::FormatDuration(options_.replica_read_wait),
                                                  " for it (--replica_read_wait)"));
  status.ForEachPayload(
      [&](absl::string_view url, const absl::Cord& payload) { waited.SetPayload(url, payload); });
  return waited;
}

grpc::ServerUnaryReactor* FrameTreeService::ListFrames(grpc::CallbackServerContext* context,
                                                       const v1::ListFramesRequest* request,
                                                       v1::ListFramesResponse* response) {
  absl::StatusOr<Caller> caller = Authorize(*context, Method::kListFrames);
  if (!caller.ok()) return Finish(context, Method::kListFrames, caller.status());
  if (absl::Status s = CheckListFrames(*request); !s.ok()) {
    return Finish(context, Method::kListFrames, s);
  }
  if (request->page_token().empty()) {
    return ReadAt(context, Method::kListFrames, request->at_revision(),
                  [this, request, response,
                   caller = *std::move(caller)](std::shared_ptr<const Snapshot> snapshot) {
                    return ListFirstPage(*listings_, Now(), std::move(snapshot), caller, *request,
                                         response);
                  });
  }
  absl::StatusOr<PageToken> token = ReadPageToken(*caller, *request);
  if (!token.ok()) return Finish(context, Method::kListFrames, token.status());
  if (std::shared_ptr<const Listing> listing =
          listings_->Find(token->revision, request->root(), Now())) {
    return Finish(context, Method::kListFrames,
                  ListNextPage(*listing, *token, *caller, *request, response));
  }
  // The listing was let go (idle, or pushed out by others): made again from its revision, if
  // that is still retained.
  auto next_page = [this, request, response, token = *token,
                    caller = *std::move(caller)](std::shared_ptr<const Snapshot> snapshot) {
    absl::StatusOr<std::shared_ptr<const Listing>> listing =
        MakeListing(std::move(snapshot), request->root());
    if (!listing.ok()) return FrameError(listing.status(), request->root(), "root");
    listings_->Put(*listing, Now());
    return ListNextPage(**listing, token, caller, *request, response);
  };
  if (token->revision > tree_->revision()) {
    // A replica may not have applied it yet (ReadAt waits for it); elsewhere no listing of
    // this server read it.
    if (waiters_ != nullptr) {
      return ReadAt(
          context, Method::kListFrames, token->revision, std::move(next_page),
          [this, token = *token](const absl::Status& missing) {
            if (token.revision <= tree_->revision()) {
              return ExpiredPageToken(token, *tree_);  // applied, and gone since
            }
            v1::ErrorDetail detail;
            detail.set_field("page_token");
            detail.set_revision(tree_->revision());
            return WithDetail(
                absl::Status(missing.code(),
                             absl::StrCat("page_token: the listing's revision ", token.revision,
                                          " is not applied on this replica yet")),
                detail);
          });
    }
    return Finish(context, Method::kListFrames,
                  InvalidField("page_token", "", "is not a page token of this server"));
  }
  // One lookup of the snapshot: a revision dropped since is an expired token, never an
  // at_revision error.
  absl::StatusOr<std::shared_ptr<const Snapshot>> snapshot = SnapshotFor(token->revision);
  if (!snapshot.ok()) {
    return Finish(context, Method::kListFrames, ExpiredPageToken(*token, *tree_));
  }
  return Finish(context, Method::kListFrames, next_page(*std::move(snapshot)));
}

grpc::ServerUnaryReactor* FrameTreeService::GetFrame(grpc::CallbackServerContext* context,
                                                     const v1::GetFrameRequest* request,
                                                     v1::GetFrameResponse* response) {
  absl::StatusOr<Caller> caller = Authorize(*context, Method::kGetFrame);
  if (!caller.ok()) return Finish(context, Method::kGetFrame, caller.status());
  if (absl::Status s = CheckGetFrame(*caller, *request); !s.ok()) {
    return Finish(context, Method::kGetFrame, s);
  }
  return ReadAt(context, Method::kGetFrame, request->at_revision(),
                [request, response](const Snapshot& snapshot) {
                  return ReadFrame(snapshot, *request, response);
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
  if (absl::Status s = CheckLookupBatch(*request, options_.limits); !s.ok()) {
    return Finish(context, Method::kLookupBatch, s);
  }
  return ReadAt(context, Method::kLookupBatch, request->at_revision(),
                [request, response, caller = *std::move(caller)](const Snapshot& snapshot) {
                  RunLookupBatch(snapshot, caller, *request, response);
                  return absl::OkStatus();
                });
}

grpc::ServerUnaryReactor* FrameTreeService::Compose(grpc::CallbackServerContext* context,
                                                    const v1::ComposeRequest* request,
                                                    v1::ComposeResponse* response) {
  absl::StatusOr<Caller> caller = Authorize(*context, Method::kCompose);
  if (!caller.ok()) return Finish(context, Method::kCompose, caller.status());
  if (absl::Status s = CheckCompose(*caller, *request, options_.limits); !s.ok()) {
    return Finish(context, Method::kCompose, s);
  }
  return ReadAt(context, Method::kCompose, request->at_revision(),
                [request, response, caller = *std::move(caller)](const Snapshot& snapshot) {
                  return RunCompose(snapshot, caller, *request, response);
                });
}

grpc::ServerUnaryReactor* FrameTreeService::Apply(grpc::CallbackServerContext* context,
                                                  const v1::ApplyRequest* request,
                                                  v1::ApplyResponse* response) {
  absl::StatusOr<Caller> caller = Authorize(*context, Method::kApply);
  if (!caller.ok()) return Finish(context, Method::kApply, caller.status());
  if (absl::Status s = CheckApply(*caller, *request); !s.ok()) {
    return Finish(context, Method::kApply, s);
  }
  return ReadAt(context, Method::kApply, request->at_revision(),
                [request, response, caller = *std::move(caller)](const Snapshot& snapshot) {
                  return RunApply(snapshot, caller, *request, response);
                });
}

grpc::ServerUnaryReactor* FrameTreeService::GetStats(grpc::CallbackServerContext* context,
                                                     const v1::GetStatsRequest* /*request*/,
                                                     v1::GetStatsResponse* response) {
  if (absl::StatusOr<Caller> caller = Authorize(*context, Method::kGetStats); !caller.ok()) {
    return Finish(context, Method::kGetStats, caller.status());
  }
  // This call counts itself, so a client sees at least one GetStats call.
  Count(Method::kGetStats, true);
  FillStats(*tree_, hub_->count(), start_time_, counters_, response);
  response->set_incarnation(incarnation_);
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

}  // namespace frametree::server
