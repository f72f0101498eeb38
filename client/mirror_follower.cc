// The follower of a Mirror: the mirror stream (WatchTreeRequest.mirror) read on its own thread,
// its snapshot built into a FrameTree aside and swapped in whole, every later event replayed
// into that tree as one revision (FrameTree::Replay), so that the copy equals the server's view
// at every revision. See FrameChange.full in the proto for what each change carries.
#include <malloc.h>
#include <pthread.h>

#include <algorithm>
#include <utility>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "client/call_context.h"
#include "client/mirror_view.h"
#include "frametree/core/status_macros.h"
#include "wire/error_detail.h"
#include "wire/frame_record.h"
#include "wire/grpc_status.h"
#include "wire/metadata.h"
#include "wire/time.h"
#include "wire/transform.h"

namespace frametree {
namespace {

bool Gone(const v1::FrameChange& change) {
  return change.kind() == v1::FrameChange::KIND_DELETED ||
         change.kind() == v1::FrameChange::KIND_EXPIRED;
}

absl::StatusOr<Sample> SampleOf(const v1::StoredSample& stored) {
  FRAMETREE_ASSIGN_OR_RETURN(
      RigidTransform X,
      RigidTransform::FromStoredDualQuaternion(DualQuaternion(
          wire::FromProto(stored.pose().real()), wire::FromProto(stored.pose().dual()))));
  return Sample{stored.stamp_ns(), X};
}

// The mirror's limits of a frame whose server limits are `server`.
HistoryLimits Capped(const HistoryLimits& server, const std::optional<HistoryLimits>& cap) {
  if (!cap) return server;
  return HistoryLimits{std::min(server.window_ns, cap->window_ns),
                       std::min(server.max_samples, cap->max_samples)};
}

// Drops what `limits` does not keep of a history (oldest first).
void Trim(std::vector<Sample>& samples, const HistoryLimits& limits) {
  if (samples.empty()) return;
  const TimeNs oldest = samples.back().stamp_ns - limits.window_ns;
  auto keep = std::lower_bound(samples.begin(), samples.end(), oldest,
                               [](const Sample& s, TimeNs t) { return s.stamp_ns < t; });
  samples.erase(samples.begin(), keep);
  if (samples.size() > static_cast<size_t>(limits.max_samples)) {
    samples.erase(samples.begin(), samples.end() - limits.max_samples);
  }
}

PutFrame Put(std::string name, std::string parent, FrameKind kind) {
  PutFrame put;
  put.name = std::move(name);
  put.parent = std::move(parent);
  put.kind = kind;
  return put;
}

void ReleaseFreedMemory() {
#ifdef __GLIBC__
  malloc_trim(0);
#endif
}

}  // namespace

Mirror::Follower::Follower(Mirror* mirror, Client& client) : mirror_(mirror), client_(client) {
  thread_ = std::thread([this] {
#ifdef __linux__
    pthread_setname_np(pthread_self(), "ft-mirror");  // (at most 15 characters)
#endif
    Run();
  });
}

Mirror::Follower::~Follower() { Stop(); }

void Mirror::Follower::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
    if (context_ != nullptr) context_->TryCancel();
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void Mirror::Follower::Fill(MirrorStatus* status) const {
  std::lock_guard<std::mutex> lock(mu_);
  status->state = state_;
  status->server_revision = server_revision_;
  status->commit_time_ns = commit_time_ns_;
  status->resyncs = resyncs_;
  status->reconnects = reconnects_;
  status->incarnation = incarnation_;
  status->last_error = last_error_;
  status->first_sync = first_sync_;
  if (behind_since_ != absl::InfinitePast()) status->behind_for = absl::Now() - behind_since_;
  status->largest_message_bytes = largest_message_bytes_;
}

absl::Status Mirror::Follower::last_error() const {
  std::lock_guard<std::mutex> lock(mu_);
  return last_error_;
}

void Mirror::Follower::SetState(MirrorStatus::State state) {
  std::lock_guard<std::mutex> lock(mu_);
  state_ = state;
}

bool Mirror::Follower::Sleep(absl::Duration d) {
  std::unique_lock<std::mutex> lock(mu_);
  wake_.wait_for(lock, absl::ToChronoNanoseconds(d), [this] { return stopping_; });
  return !stopping_;
}

void Mirror::Follower::MarkFresh() {
  mirror_->fresh_at_ns_.store(absl::ToUnixNanos(absl::Now()), std::memory_order_release);
}

void Mirror::Follower::Run() {
  absl::Duration backoff = mirror_->options_.initial_backoff;
  while (true) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (stopping_) return;
    }
    const bool fresh = tree_ == nullptr || resync_;
    const int64_t applied_before = applied_;
    absl::Status ended = RunStream(fresh);
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (stopping_) return;
      last_error_ = ended;
      ++reconnects_;
      state_ = tree_ == nullptr ? MirrorStatus::State::kConnecting
               : resync_        ? MirrorStatus::State::kResyncing
                                : MirrorStatus::State::kDisconnected;
    }
    // A stream that made progress reconnects at once; one that failed waits, longer each time.
    if (applied_ != applied_before || (fresh && tree_ != nullptr && !resync_)) {
      backoff = mirror_->options_.initial_backoff;
      if (resync_) continue;
    }
    if (!Sleep(client::Jittered(backoff, client_.options().retry.jitter))) return;
    backoff = std::min(backoff * 2, mirror_->options_.max_backoff);
  }
}

bool Mirror::Follower::NeedsFreshCopy(const absl::Status& status) const {
  const std::optional<v1::ErrorDetail> detail = wire::PayloadDetail(status);
  if (absl::IsOutOfRange(status)) {
    // A server behind this mirror (a replica that has not applied our revision yet) will
    // catch up: resume later. Otherwise our revision is no longer retained.
    return !(detail && detail->revision() > 0 && detail->revision() < applied_);
  }
  // The stream fell behind the retained revisions (not: too many watch streams, which a
  // later attempt may pass), or the credentials were reloaded (another view).
  if (absl::IsResourceExhausted(status)) return absl::StrContains(status.message(), "fell behind");
  return absl::IsAborted(status);
}

absl::StatusOr<Mirror::Follower::FrameLimits> Mirror::Follower::LimitsOf(
    const v1::Frame& frame) const {
  FrameLimits limits;
  if (frame.has_time_to_live()) {
    FRAMETREE_ASSIGN_OR_RETURN(TimeNs ttl, wire::FromProto(frame.time_to_live(), "ttl"));
    limits.ttl_ns = ttl;
  }
  HistoryLimits server;
  if (frame.has_history_window()) {
    FRAMETREE_ASSIGN_OR_RETURN(server.window_ns,
                               wire::FromProto(frame.history_window(), "history_window"));
  }
  if (frame.max_samples() > 0) server.max_samples = frame.max_samples();
  limits.history = Capped(server, mirror_->options_.max_history);
  return limits;
}

absl::StatusOr<FrameRecord> Mirror::Follower::RecordOf(const v1::FrameChange& change) const {
  const v1::Frame& frame = change.frame();
  FrameRecord r;
  r.name = frame.name();
  r.parent = change.view_root() ? "" : frame.parent();
  r.kind = wire::FrameKindFromProto(frame.kind());
  r.samples.reserve(change.history_size());
  for (const v1::StoredSample& stored : change.history()) {
    FRAMETREE_ASSIGN_OR_RETURN(Sample s, SampleOf(stored));
    r.samples.push_back(s);
  }
  if (r.kind == FrameKind::kDynamic) {
    FRAMETREE_ASSIGN_OR_RETURN(FrameLimits limits, LimitsOf(frame));
    r.ttl_ns = limits.ttl_ns;
    r.history = limits.history;
  }
  r.authority = frame.authority();
  r.modified_revision = frame.modified_revision();
  if (change.has_last_arrival()) r.last_arrival_ns = wire::FromTimestamp(change.last_arrival());
  r.depth = frame.depth();
  r.child_count = frame.child_count();
  return r;
}

absl::Status Mirror::Follower::AddSnapshotPart(const v1::WatchTreeEvent& event) {
  for (const v1::FrameChange& change : event.changes()) {
    if (!change.full()) {
      return absl::FailedPreconditionError(
          "the server sent a snapshot without sample histories: it does not support mirror "
          "streams (WatchTreeRequest.mirror; an older release)");
    }
    FRAMETREE_ASSIGN_OR_RETURN(FrameRecord record, RecordOf(change));
    if (building_continues_ && !building_.empty() && building_.back().name == record.name) {
      std::vector<Sample>& history = building_.back().samples;
      history.insert(history.end(), record.samples.begin(), record.samples.end());
    } else if (building_continues_) {
      return ProtocolError(absl::StrCat("the history of '", building_.back().name, "' broke off"));
    } else {
      building_.push_back(std::move(record));
    }
    building_continues_ = change.history_continues();
    if (change.view_root()) {
      roots_[change.frame().name()] = {change.frame().parent(), change.frame().depth()};
    }
  }
  return absl::OkStatus();
}

absl::Status Mirror::Follower::SwapIn(const v1::WatchTreeEvent& event) {
  if (building_continues_) return ProtocolError("the snapshot ended inside a frame's history");
  if (mirror_->options_.max_history) {
    for (FrameRecord& r : building_) {
      if (r.kind == FrameKind::kDynamic) Trim(r.samples, r.history);
    }
  }
  FrameTreeOptions tree_options;
  tree_options.retained_revisions = std::max(1, mirror_->options_.retained_revisions);
  absl::StatusOr<std::unique_ptr<FrameTree>> tree = FrameTree::Restore(
      tree_options, event.revision(), wire::FromTimestamp(event.commit_time()), building_);
  std::vector<FrameRecord>().swap(building_);
  // The records were a second copy of the whole tree: give their pages back (glibc keeps freed
  // heap; a process holding a big copy would otherwise keep twice its size).
  ReleaseFreedMemory();
  if (!tree.ok())
    return ProtocolError(absl::StrCat("the snapshot is not a tree: ", tree.status().message()));
  const bool resynced = tree_ != nullptr;
  std::string incarnation;
  {
    std::lock_guard<std::mutex> lock(mu_);
    incarnation = incarnation_;
  }
  if (resynced && event.revision() < applied_ && incarnation == applied_incarnation_) {
    // A server behind the copy (another replica): never go back in revisions on one history.
    return absl::UnavailableError(absl::StrCat("the server is at revision ", event.revision(),
                                               ", behind this mirror's ", applied_));
  }
  applied_incarnation_ = incarnation;
  tree_ = std::shared_ptr<FrameTree>(std::move(*tree));
  prepared_.clear();  // (they name frames of the tree before)
  applied_ = event.revision();
  resync_ = false;
  // roots_ was rebuilt from this snapshot's parts (cleared when the stream started afresh).
  published_roots_.reset();
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (resynced) ++resyncs_;
    if (!resynced) first_sync_ = absl::Now() - started_;
    state_ = MirrorStatus::State::kLive;
    last_error_ = absl::OkStatus();
  }
  MarkFresh();
  PublishView(wire::FromTimestamp(event.commit_time()));
  return absl::OkStatus();
}

void Mirror::Follower::PublishView(TimeNs commit_time_ns) {
  auto view = std::make_shared<View>();
  view->tree = tree_;
  view->snapshot = tree_->snapshot();
  view->revision = std::max(applied_, view->snapshot->revision());
  if (published_roots_ == nullptr) published_roots_ = std::make_shared<const ViewRoots>(roots_);
  view->view_roots = published_roots_;
  {
    std::lock_guard<std::mutex> lock(mu_);
    commit_time_ns_ = commit_time_ns;
    applied_published_ = view->revision;
    if (applied_published_ >= server_revision_) behind_since_ = absl::InfinitePast();
  }
  const int64_t revision = view->revision;
  mirror_->Publish(std::move(view));
  if (mirror_->options_.on_revision) mirror_->options_.on_revision(revision);
}

absl::Status Mirror::Follower::CheckHistory(const Snapshot& after, const v1::Frame& frame,
                                            int64_t revision) const {
  // Its newest stamp, and, when the mirror keeps every sample, its oldest stamp and count too.
  if (frame.kind() != v1::FRAME_KIND_DYNAMIC) return absl::OkStatus();
  const std::optional<Snapshot::HistoryExtent> extent = after.Extent(frame.name());
  const bool same = extent.has_value() &&
                    (frame.sample_count() == 0
                         ? extent->count == 0
                         : extent->newest_ns == wire::FromTimestamp(frame.newest_stamp()) &&
                               (mirror_->options_.max_history.has_value() ||
                                (extent->count == frame.sample_count() &&
                                 extent->oldest_ns == wire::FromTimestamp(frame.oldest_stamp()))));
  if (same) return absl::OkStatus();
  return ProtocolError(absl::StrCat("revision ", revision, " left the history of '", frame.name(),
                                    "' other than the server's"));
}

absl::StatusOr<bool> Mirror::Follower::ApplyOneSample(const v1::WatchTreeEvent& event) {
  if (mirror_->options_.max_history.has_value() || event.changes_size() != 1) return false;
  const v1::FrameChange& change = event.changes(0);
  const v1::Frame& frame = change.frame();
  if (change.full() || Gone(change) || change.written_size() != 1 ||
      frame.kind() != v1::FRAME_KIND_DYNAMIC) {
    return false;
  }
  // The batch of ReplaySample keeps the frame's TTL and history limits: the event's must be
  // the copy's (a revision that changes them takes the general path).
  FRAMETREE_ASSIGN_OR_RETURN(FrameLimits limits, LimitsOf(frame));
  auto it = prepared_.find(frame.name());
  if (it == prepared_.end() || it->second.sample.authority() != event.authority()) {
    // The frame's parent in the copy (a view root has none), and its limits.
    absl::StatusOr<FrameRecord> held = tree_->snapshot()->GetFrame(frame.name(), false);
    if (!held.ok() || held->kind != FrameKind::kDynamic) return false;  // (the general path says)
    if (prepared_.size() >= kMaxPreparedSamples) prepared_.clear();
    it = prepared_
             .insert_or_assign(frame.name(), Prepared{PreparedSample(frame.name(), held->parent,
                                                                     event.authority()),
                                                      FrameLimits{held->ttl_ns, held->history}})
             .first;
  }
  if (!(limits == it->second.limits)) return false;
  FRAMETREE_ASSIGN_OR_RETURN(Sample sample, SampleOf(change.written(0)));
  if (absl::Status s =
          tree_->ReplaySample(it->second.sample, PoseInput{sample.stamp_ns, sample.X_PC},
                              event.revision(), wire::FromTimestamp(event.commit_time()),
                              /*allow_gap=*/true);
      !s.ok()) {
    return ProtocolError(
        absl::StrCat("revision ", event.revision(), " does not apply: ", s.message()));
  }
  FRAMETREE_RETURN_IF_ERROR(CheckHistory(*tree_->snapshot(), frame, event.revision()));
  return true;
}

absl::Status Mirror::Follower::ApplyEvent(const v1::WatchTreeEvent& event) {
  FRAMETREE_ASSIGN_OR_RETURN(bool applied, ApplyOneSample(event));
  if (applied) {
    applied_ = std::max(applied_, event.revision());
    PublishView(wire::FromTimestamp(event.commit_time()));
    return absl::OkStatus();
  }
  // The general path: the prepared samples' parents may change below.
  prepared_.clear();
  const std::optional<HistoryLimits>& cap = mirror_->options_.max_history;
  std::shared_ptr<const Snapshot> current = tree_->snapshot();
  const Snapshot& cur = *current;
  WriteBatch batch;
  batch.authority = event.authority();
  std::vector<const v1::FrameChange*> gone, full, delta;
  for (const v1::FrameChange& change : event.changes()) {
    (Gone(change) ? gone : change.full() ? full : delta).push_back(&change);
  }
  const auto parent_of = [&cur](const std::string& name) -> std::optional<std::string> {
    absl::StatusOr<FrameRecord> r = cur.GetFrame(name, false);
    if (!r.ok()) return std::nullopt;
    return r->parent;
  };
  // 1. Frames that move detach first (to a root of the copy): no step below makes a cycle.
  absl::flat_hash_set<std::string> detached;
  for (const v1::FrameChange* change : full) {
    const std::string& name = change->frame().name();
    const std::string parent = change->view_root() ? "" : change->frame().parent();
    absl::StatusOr<FrameRecord> existing = cur.GetFrame(name, false);
    if (!existing.ok() || existing->parent.empty() || existing->parent == parent) continue;
    batch.ops.push_back(Put(name, "", existing->kind));
    detached.insert(name);
  }
  // 2. Frames that went, with what is still below them in the copy.
  absl::flat_hash_set<std::string> going;
  for (const v1::FrameChange* change : gone) going.insert(change->frame().name());
  for (const v1::FrameChange* change : gone) {
    const std::string& name = change->frame().name();
    if (!cur.Contains(name)) continue;
    bool covered = false;  // deleted with an ancestor that goes too
    std::optional<std::string> up = parent_of(name);
    for (int guard = 0; up && !up->empty() && guard < (1 << 20); ++guard) {
      if (detached.contains(*up)) break;
      if (going.contains(*up)) {
        covered = true;
        break;
      }
      up = parent_of(*up);
    }
    if (!covered) batch.ops.push_back(DeleteFrame{.name = name, .recursive = true});
    roots_.erase(name);
    published_roots_.reset();
  }
  // 3. Frames sent whole, parents before children.
  absl::flat_hash_map<std::string, const v1::FrameChange*> pending;
  for (const v1::FrameChange* change : full) pending[change->frame().name()] = change;
  std::vector<const v1::FrameChange*> ordered;
  absl::flat_hash_set<std::string> placed;
  for (const v1::FrameChange* change : full) {
    std::vector<const v1::FrameChange*> chain;  // this frame and its unplaced pending ancestors
    for (const v1::FrameChange* c = change; c != nullptr && !placed.contains(c->frame().name());) {
      chain.push_back(c);
      placed.insert(c->frame().name());
      auto it = c->view_root() ? pending.end() : pending.find(c->frame().parent());
      c = it == pending.end() ? nullptr : it->second;
    }
    ordered.insert(ordered.end(), chain.rbegin(), chain.rend());
  }
  for (const v1::FrameChange* change : ordered) {
    FRAMETREE_ASSIGN_OR_RETURN(FrameRecord r, RecordOf(*change));
    if (r.kind == FrameKind::kDynamic) Trim(r.samples, r.history);
    absl::StatusOr<FrameRecord> existing = cur.GetFrame(r.name, false);
    const bool same_place = existing.ok() && !detached.contains(r.name) &&
                            existing->parent == r.parent && existing->kind == r.kind;
    if (same_place && r.kind == FrameKind::kDynamic) {
      // A history replaced whole (its limits changed): clear it by a change of kind.
      PutFrame clear = Put(r.name, r.parent, FrameKind::kStatic);
      clear.poses.push_back(PoseInput{});
      batch.ops.push_back(std::move(clear));
    }
    PutFrame put = Put(r.name, r.parent, r.kind);
    for (const Sample& s : r.samples) put.poses.push_back(PoseInput{s.stamp_ns, s.X_PC});
    if (r.kind == FrameKind::kDynamic) {
      put.ttl_ns = r.ttl_ns.value_or(0);
      put.history = r.history;
    }
    batch.ops.push_back(std::move(put));
    if (change->view_root()) {
      roots_[r.name] = {change->frame().parent(), change->frame().depth()};
      published_roots_.reset();
    } else if (roots_.erase(r.name) > 0) {
      published_roots_.reset();
    }
  }
  // 4. Dynamic frames updated in place: the samples written.
  for (const v1::FrameChange* change : delta) {
    FRAMETREE_ASSIGN_OR_RETURN(FrameRecord r, RecordOf(*change));
    absl::StatusOr<FrameRecord> existing = cur.GetFrame(r.name, false);
    if (!existing.ok() || existing->kind != FrameKind::kDynamic) {
      return ProtocolError(
          absl::StrCat("an update of '", r.name, "', which the copy does not hold"));
    }
    PutFrame put = Put(r.name, existing->parent, FrameKind::kDynamic);
    std::vector<Sample> written;
    for (const v1::StoredSample& stored : change->written()) {
      FRAMETREE_ASSIGN_OR_RETURN(Sample s, SampleOf(stored));
      written.push_back(s);
    }
    if (cap && !written.empty()) {
      // Samples older than the mirror's own window would be refused: they are not kept anyway.
      std::optional<Sample> newest = cur.NewestSample(r.name);
      const TimeNs top =
          std::max(newest ? newest->stamp_ns : written.back().stamp_ns, written.back().stamp_ns);
      std::erase_if(written,
                    [&](const Sample& s) { return s.stamp_ns < top - r.history.window_ns; });
    }
    for (const Sample& s : written) put.poses.push_back(PoseInput{s.stamp_ns, s.X_PC});
    put.ttl_ns = r.ttl_ns.value_or(0);
    put.history = r.history;
    batch.ops.push_back(std::move(put));
  }

  if (!batch.ops.empty()) {
    ChangeEvent replay;
    replay.revision = event.revision();
    replay.commit_time_ns = wire::FromTimestamp(event.commit_time());
    replay.authority = event.authority();
    replay.batch = std::move(batch);
    if (absl::Status s = tree_->Replay(replay, /*allow_gap=*/true); !s.ok()) {
      return ProtocolError(
          absl::StrCat("revision ", event.revision(), " does not apply: ", s.message()));
    }
    // What the server says each frame's history holds now.
    std::shared_ptr<const Snapshot> after = tree_->snapshot();
    for (const std::vector<const v1::FrameChange*>* changes : {&full, &delta}) {
      for (const v1::FrameChange* change : *changes) {
        FRAMETREE_RETURN_IF_ERROR(CheckHistory(*after, change->frame(), event.revision()));
      }
    }
  }
  applied_ = std::max(applied_, event.revision());
  PublishView(wire::FromTimestamp(event.commit_time()));
  return absl::OkStatus();
}

}  // namespace frametree
