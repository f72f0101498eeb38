// A Mirror's reads: the Client's read methods answered from the copy, with the values and
// errors the server would send (its lookup run, wire/run_lookup.h) as the Client would read them
// back (canonical, re-normalised transforms). The follower lives in mirror_follower.cc.
#include "client/mirror.h"

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "client/mirror_view.h"
#include "frametree/core/packed_points.h"
#include "frametree/core/status_macros.h"
#include "wire/error_detail.h"
#include "wire/frame_record.h"
#include "wire/lookup.h"
#include "wire/overflow.h"
#include "wire/run_lookup.h"
#include "wire/transform.h"

namespace frametree {
namespace {

// A transform as a Client reads it from a reply: canonical sign, re-normalised (what
// RigidTransform::FromDualQuaternion does to the reply's components, whose checks a finite
// result of the tree passes).
RigidTransform AsSent(const RigidTransform& X) { return X.Canonicalized().Normalized(); }

// A lookup's answer as a Client reads it from the server's reply at `revision` (the reply has no
// source time: a time-travel lookup reports the target leg's).
LookupResult AsSent(LookupResult result, int64_t revision) {
  result.X_TS = AsSent(result.X_TS);
  result.source_time_ns.reset();
  result.revision = revision;
  return result;
}

// An inline transform as the server reads what a Client sends.
absl::StatusOr<RigidTransform> AsReceived(const RigidTransform& X, const std::string& field) {
  v1::TransformInput in;
  wire::ToProto(X, &in);
  return wire::FromProto(in, field);
}

std::atomic<uint64_t> next_mirror_id{1};

// The status with another message, its payloads (the ErrorDetail) kept.
absl::Status Reworded(const absl::Status& status, std::string message) {
  absl::Status out(status.code(), message);
  status.ForEachPayload(
      [&](absl::string_view url, const absl::Cord& payload) { out.SetPayload(url, payload); });
  return out;
}

}  // namespace

const char* MirrorStateName(MirrorStatus::State state) {
  switch (state) {
    case MirrorStatus::State::kConnecting:
      return "connecting";
    case MirrorStatus::State::kLive:
      return "live";
    case MirrorStatus::State::kResyncing:
      return "resyncing";
    case MirrorStatus::State::kDisconnected:
      return "disconnected";
  }
  return "unknown";
}

Mirror::Mirror(Client& client, MirrorOptions options)
    : options_(std::move(options)), id_(next_mirror_id.fetch_add(1)) {
  (void)client;
}

std::unique_ptr<Mirror> Mirror::Start(Client& client, MirrorOptions options) {
  std::unique_ptr<Mirror> mirror(new Mirror(client, std::move(options)));
  mirror->follower_ = std::make_unique<Follower>(mirror.get(), client);
  return mirror;
}

std::unique_ptr<Mirror> Mirror::Start(std::shared_ptr<grpc::Channel> channel, MirrorOptions options,
                                      const ClientOptions& client_options) {
  std::unique_ptr<Client> client = Client::FromChannel(std::move(channel), client_options);
  std::unique_ptr<Mirror> mirror(new Mirror(*client, std::move(options)));
  mirror->own_client_ = std::move(client);
  mirror->follower_ = std::make_unique<Follower>(mirror.get(), *mirror->own_client_);
  return mirror;
}

Mirror::~Mirror() {
  follower_->Stop();  // first: its thread (an on_revision callback) may still call status()
  follower_.reset();
}

void Mirror::Publish(std::shared_ptr<const View> view) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    const_cast<View*>(view.get())->epoch = epoch_.load(std::memory_order_relaxed) + 1;
    view_ = std::move(view);
    revision_.store(view_->revision, std::memory_order_release);
    epoch_.store(view_->epoch, std::memory_order_release);
  }
  published_.notify_all();
}

absl::Status Mirror::WaitUntilSynced(absl::Time deadline) const {
  std::unique_lock<std::mutex> lock(mu_);
  const bool synced = published_.wait_until(lock, absl::ToChronoTime(deadline),
                                            [this] { return view_ != nullptr; });
  if (synced) return absl::OkStatus();
  lock.unlock();
  const absl::Status last = follower_->last_error();
  return absl::DeadlineExceededError(
      absl::StrCat("the mirror has no copy of the tree yet",
                   last.ok() ? "" : absl::StrCat(" (last stream error: ", last.ToString(), ")")));
}

absl::Status Mirror::WaitForRevision(int64_t revision, absl::Time deadline) const {
  std::unique_lock<std::mutex> lock(mu_);
  const bool reached = published_.wait_until(lock, absl::ToChronoTime(deadline), [&] {
    return view_ != nullptr && view_->revision >= revision;
  });
  if (reached) return absl::OkStatus();
  return absl::DeadlineExceededError(absl::StrCat(
      "the mirror is at revision ", view_ ? view_->revision : 0, ", not yet at ", revision));
}

int64_t Mirror::revision() const { return revision_.load(std::memory_order_acquire); }

MirrorStatus Mirror::status() const {
  MirrorStatus status;
  follower_->Fill(&status);
  std::shared_ptr<const View> view;
  {
    std::lock_guard<std::mutex> lock(mu_);
    view = view_;
  }
  if (view != nullptr) {
    status.revision = view->revision;
    status.frames = view->snapshot->frame_count();
    status.approximate_bytes = view->snapshot->ApproximateBytes();
    status.replayed_in_place = view->tree->fast_path_revisions();
  }
  status.server_revision = std::max(status.server_revision, status.revision);
  status.behind = status.server_revision - status.revision;
  const int64_t fresh = fresh_at_ns_.load(std::memory_order_acquire);
  if (fresh != 0) status.age = absl::Now() - absl::FromUnixNanos(fresh);
  return status;
}

absl::StatusOr<const Mirror::View*> Mirror::Current() const {
  // One cached view per thread: the shared view is re-read (under mu_, a pointer copy) only
  // when the mirror published another, so steady reads touch no written cache line.
  thread_local struct {
    uint64_t mirror = 0;
    uint64_t epoch = 0;
    std::shared_ptr<const View> view;
  } cache;
  const uint64_t epoch = epoch_.load(std::memory_order_acquire);
  if (cache.mirror != id_ || cache.epoch != epoch || cache.view == nullptr) {
    std::lock_guard<std::mutex> lock(mu_);
    cache.view = view_;
    cache.mirror = id_;
    cache.epoch = view_ ? view_->epoch : 0;
  }
  if (cache.view == nullptr) {
    return absl::UnavailableError(absl::StrCat("the mirror has no copy of the tree yet (",
                                               MirrorStateName(status().state), ")"));
  }
  if (options_.staleness_bound > absl::ZeroDuration()) {
    const absl::Duration age =
        absl::Now() - absl::FromUnixNanos(fresh_at_ns_.load(std::memory_order_acquire));
    if (age > options_.staleness_bound) {
      v1::ErrorDetail detail;
      detail.set_revision(cache.view->revision);
      return wire::WithDetail(
          absl::UnavailableError(absl::StrCat(
              "stale mirror: nothing heard from the server for ", absl::FormatDuration(age),
              " (staleness bound ", absl::FormatDuration(options_.staleness_bound),
              "); the last revision applied is ", cache.view->revision)),
          detail);
    }
  }
  return cache.view.get();
}

absl::StatusOr<std::pair<std::shared_ptr<const Snapshot>, int64_t>> Mirror::SnapshotFor(
    const View& view, int64_t at_revision) const {
  if (at_revision == 0 || at_revision == view.revision) {
    return std::make_pair(view.snapshot, view.revision);
  }
  if (at_revision >= view.snapshot->revision() && at_revision < view.revision) {
    // Revisions after the copy's newest that changed nothing in its view (progress events).
    return std::make_pair(view.snapshot, at_revision);
  }
  v1::ErrorDetail detail;
  detail.set_revision(view.revision);
  detail.set_field("at_revision");
  if (at_revision < 0) {
    return wire::WithDetail(absl::InvalidArgumentError("at_revision: must be >= 0"), detail);
  }
  if (at_revision > view.revision) {
    return wire::WithDetail(absl::OutOfRangeError(absl::StrCat(
                                "revision ", at_revision, " is not in the mirror yet (it has ",
                                view.revision, "; WaitForRevision waits for it)")),
                            detail);
  }
  absl::StatusOr<std::shared_ptr<const Snapshot>> at = view.tree->SnapshotAt(at_revision);
  if (!at.ok()) {
    return wire::WithDetail(
        absl::OutOfRangeError(absl::StrCat(
            "revision ", at_revision, " is older than the mirror keeps (revisions ",
            view.tree->oldest_retained_revision(), "..", view.revision,
            "; MirrorOptions::retained_revisions = ", options_.retained_revisions, ")")),
        detail);
  }
  return std::make_pair(*std::move(at), at_revision);
}

absl::Status Mirror::Explain(const View& view, const absl::Status& status, int64_t revision) const {
  std::optional<v1::ErrorDetail> detail = wire::PayloadDetail(status);
  absl::Status out = status;
  if (detail) {
    detail->set_revision(revision);
    out = wire::WithDetail(absl::Status(status.code(), status.message()), *detail);
  }
  std::string note;
  if (absl::IsNotFound(status) && !options_.root.empty()) {
    note = absl::StrCat(" (this mirror holds only the subtree of '", options_.root, "')");
  } else if (absl::IsFailedPrecondition(status) && !view.view_roots->empty()) {
    note =
        " (the path may leave this mirror's view: it holds the frames its credential may "
        "read" +
        std::string(options_.root.empty() ? "" : " in its subtree") + ")";
  } else if (absl::IsOutOfRange(status) && options_.max_history) {
    note = absl::StrCat(" (this mirror keeps at most ", options_.max_history->max_samples,
                        " samples and ",
                        absl::FormatDuration(absl::Nanoseconds(options_.max_history->window_ns)),
                        " of history per frame, MirrorOptions::max_history; the server may "
                        "have older samples)");
  }
  if (note.empty()) return out;
  return Reworded(out, absl::StrCat(out.message(), note));
}

absl::StatusOr<LookupResult> Mirror::LookupIn(const View& view, const Snapshot& snapshot,
                                              int64_t revision, const LookupQuery& query,
                                              const std::string& field) const {
  if (query.fixed_frame.empty()) {
    // The fast path: the engine's lookup, as the server runs it.
    absl::StatusOr<LookupResult> result = snapshot.Lookup(
        query.target, query.source, query.time,
        LookupOptions{.interpolation = query.interpolation, .want_path = query.include_path});
    if (result.ok() && wire::IsFinite(result->X_TS)) return AsSent(*std::move(result), revision);
  }
  // The request as the server parses it (its checks and errors), then the server's run.
  v1::LookupRequest request;
  client::ToProto(query, &request);
  absl::StatusOr<wire::LookupSpec> spec = wire::FromProto(request, field);
  if (!spec.ok()) return Explain(view, spec.status(), revision);
  absl::StatusOr<LookupResult> result = wire::RunLookup(snapshot, *spec);
  if (!result.ok()) return Explain(view, result.status(), revision);
  return AsSent(*std::move(result), revision);
}

absl::StatusOr<LookupResult> Mirror::Lookup(const std::string& target, const std::string& source,
                                            const LookupTime& time) const {
  FRAMETREE_ASSIGN_OR_RETURN(const View* view, Current());
  // The fast path without building a query (the hot loop of a control process).
  absl::StatusOr<LookupResult> result = view->snapshot->Lookup(target, source, time);
  if (result.ok() && wire::IsFinite(result->X_TS)) {
    return AsSent(*std::move(result), view->revision);
  }
  return LookupIn(*view, *view->snapshot, view->revision, LookupQuery::Of(target, source, time),
                  "");
}

absl::StatusOr<LookupResult> Mirror::Lookup(const LookupQuery& query, int64_t at_revision) const {
  FRAMETREE_ASSIGN_OR_RETURN(const View* view, Current());
  FRAMETREE_ASSIGN_OR_RETURN(auto at, SnapshotFor(*view, at_revision));
  return LookupIn(*view, *at.first, at.second, query, "");
}

absl::StatusOr<LookupBatchResult> Mirror::LookupBatch(const std::vector<LookupQuery>& queries,
                                                      int64_t at_revision) const {
  FRAMETREE_ASSIGN_OR_RETURN(const View* view, Current());
  FRAMETREE_ASSIGN_OR_RETURN(auto at, SnapshotFor(*view, at_revision));
  LookupBatchResult out;
  out.revision = at.second;
  out.results.reserve(queries.size());
  for (size_t i = 0; i < queries.size(); ++i) {
    out.results.push_back(
        LookupIn(*view, *at.first, at.second, queries[i], absl::StrCat("lookups[", i, "]")));
  }
  return out;
}

absl::StatusOr<RigidTransform> Mirror::TermIn(const View& view, const Snapshot& snapshot,
                                              int64_t revision, const ComposeTerm& term,
                                              const std::string& field) const {
  RigidTransform X = RigidTransform::Identity();
  if (const auto* inline_X = std::get_if<RigidTransform>(&term.term)) {
    FRAMETREE_ASSIGN_OR_RETURN(X, AsReceived(*inline_X, absl::StrCat(field, ".transform")));
  } else {
    // The server uses the lookup's value as computed, before it is sent.
    const LookupQuery& query = std::get<LookupQuery>(term.term);
    v1::LookupRequest request;
    client::ToProto(query, &request);
    absl::StatusOr<wire::LookupSpec> spec =
        wire::FromProto(request, absl::StrCat(field, ".lookup"));
    if (!spec.ok()) return Explain(view, spec.status(), revision);
    absl::StatusOr<LookupResult> result = wire::RunLookup(snapshot, *spec);
    if (!result.ok()) return Explain(view, result.status(), revision);
    X = result->X_TS;
  }
  return term.invert ? X.Inverse() : X;
}

absl::StatusOr<TransformResult> Mirror::Compose(const std::vector<ComposeTerm>& terms,
                                                int64_t at_revision) const {
  FRAMETREE_ASSIGN_OR_RETURN(const View* view, Current());
  FRAMETREE_ASSIGN_OR_RETURN(auto at, SnapshotFor(*view, at_revision));
  if (terms.empty()) return wire::InvalidField("terms", "", "empty: nothing to compose");
  RigidTransform X = RigidTransform::Identity();
  for (size_t i = 0; i < terms.size(); ++i) {
    const std::string field = absl::StrCat("terms[", i, "]");
    FRAMETREE_ASSIGN_OR_RETURN(RigidTransform term,
                               TermIn(*view, *at.first, at.second, terms[i], field));
    X = X * term;
    if (!wire::IsFinite(X)) return wire::ResultOverflow(field, "the product up to this term");
  }
  return TransformResult{AsSent(X.Normalized()), at.second};
}

absl::StatusOr<ApplyResult> Mirror::Apply(const ComposeTerm& X_AB_term,
                                          const std::vector<Vector3>& points_B,
                                          const std::vector<Vector3>& vectors_B,
                                          const std::vector<RigidTransform>& poses_B,
                                          int64_t at_revision) const {
  FRAMETREE_ASSIGN_OR_RETURN(const View* view, Current());
  FRAMETREE_ASSIGN_OR_RETURN(auto at, SnapshotFor(*view, at_revision));
  FRAMETREE_ASSIGN_OR_RETURN(const RigidTransform X_AB,
                             TermIn(*view, *at.first, at.second, X_AB_term, "transform"));
  ApplyResult out;
  out.revision = at.second;
  out.X_AB = AsSent(X_AB);
  // Packed as the request carries them, mapped by the server's kernels.
  for (const auto& [in, result, name, what, rotate_only] :
       {std::tuple{&points_B, &out.points_A, "points", "X_AB applied to the point", false},
        std::tuple{&vectors_B, &out.vectors_A, "vectors", "R_AB applied to the vector", true}}) {
    std::vector<double> packed;
    packed.reserve(in->size() * 3);
    for (const Vector3& v : *in) packed.insert(packed.end(), {v.x, v.y, v.z});
    std::vector<double> mapped(packed.size());
    if (rotate_only) {
      RotatePackedVectors(X_AB, packed, absl::MakeSpan(mapped));
    } else {
      TransformPackedPoints(X_AB, packed, absl::MakeSpan(mapped));
    }
    for (size_t i = 0; i < mapped.size(); ++i) {
      if (!std::isfinite(mapped[i]))
        return wire::ResultOverflow(absl::StrCat(name, "[", i, "]"), what);
    }
    result->reserve(in->size());
    for (size_t i = 0; i + 2 < mapped.size(); i += 3) {
      result->push_back(Vector3(mapped[i], mapped[i + 1], mapped[i + 2]));
    }
  }
  for (size_t i = 0; i < poses_B.size(); ++i) {
    FRAMETREE_ASSIGN_OR_RETURN(RigidTransform X_BC,
                               AsReceived(poses_B[i], absl::StrCat("poses[", i, "]")));
    const RigidTransform X_AC = X_AB * X_BC;
    if (!wire::IsFinite(X_AC)) {
      return wire::ResultOverflow(absl::StrCat("poses[", i, "]"), "X_AB * X_BC");
    }
    out.poses_A.push_back(AsSent(X_AC));
  }
  return out;
}

FrameInfo Mirror::InfoOf(const View& view, const FrameRecord& record) const {
  v1::Frame frame;
  wire::ToProto(record, &frame);
  if (auto it = view.view_roots->find(record.name); it != view.view_roots->end()) {
    frame.set_parent(it->second.first);
  }
  absl::StatusOr<FrameInfo> info = client::FromProto(frame);
  FrameInfo out = info.ok() ? *std::move(info) : FrameInfo{};
  // Depths as the server counts them: below the view root's own depth.
  if (!view.view_roots->empty()) {
    std::string top = record.name;
    for (int guard = 0; guard < (1 << 20); ++guard) {
      absl::StatusOr<FrameRecord> up = view.snapshot->GetFrame(top, false);
      if (!up.ok() || up->parent.empty()) break;
      top = up->parent;
    }
    if (auto it = view.view_roots->find(top); it != view.view_roots->end()) {
      out.depth += it->second.second;
    }
  }
  return out;
}

absl::StatusOr<FrameList> Mirror::ListFrames(const std::string& root, int64_t at_revision) const {
  FRAMETREE_ASSIGN_OR_RETURN(const View* view, Current());
  FRAMETREE_ASSIGN_OR_RETURN(auto at, SnapshotFor(*view, at_revision));
  if (!root.empty()) {
    if (absl::Status s = wire::CheckFrameName(root, "root"); !s.ok()) {
      return Explain(*view, s, at.second);
    }
  }
  absl::StatusOr<std::vector<FrameRecord>> records = at.first->ListFrames(root, true);
  if (!records.ok()) {
    v1::ErrorDetail detail;
    detail.set_frame(root);
    detail.set_field("root");
    return Explain(*view, wire::WithDetail(records.status(), detail), at.second);
  }
  FrameList out;
  out.revision = at.second;
  out.frames.reserve(records->size());
  for (const FrameRecord& record : *records) out.frames.push_back(InfoOf(*view, record));
  std::stable_sort(out.frames.begin(), out.frames.end(),
                   [](const FrameInfo& a, const FrameInfo& b) { return a.depth < b.depth; });
  return out;
}

absl::StatusOr<FrameAt> Mirror::GetFrame(const std::string& name, int64_t at_revision) const {
  FRAMETREE_ASSIGN_OR_RETURN(const View* view, Current());
  FRAMETREE_ASSIGN_OR_RETURN(auto at, SnapshotFor(*view, at_revision));
  if (absl::Status s = wire::CheckFrameName(name, "name"); !s.ok()) {
    return Explain(*view, s, at.second);
  }
  absl::StatusOr<FrameRecord> record = at.first->GetFrame(name, true);
  if (!record.ok()) {
    v1::ErrorDetail detail;
    detail.set_frame(name);
    detail.set_field("name");
    return Explain(*view, wire::WithDetail(record.status(), detail), at.second);
  }
  return FrameAt{at.second, InfoOf(*view, *record)};
}

absl::StatusOr<std::shared_ptr<const Snapshot>> Mirror::snapshot(int64_t at_revision) const {
  FRAMETREE_ASSIGN_OR_RETURN(const View* view, Current());
  FRAMETREE_ASSIGN_OR_RETURN(auto at, SnapshotFor(*view, at_revision));
  return at.first;
}

}  // namespace frametree
