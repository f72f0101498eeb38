#include "store/etcd_store.h"

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <deque>
#include <map>
#include <random>
#include <set>
#include <thread>
#include <utility>
#include <variant>

#include "absl/base/thread_annotations.h"
#include "absl/cleanup/cleanup.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/synchronization/mutex.h"
#include "etcd/rpc.grpc.pb.h"
#include "frametree/core/status_macros.h"
#include "store/etcd_grpc.h"
#include "store/etcd_load.h"
#include "store/etcd_staging.h"
#include "store/etcd_values.h"
#include "store/write_queue.h"

namespace frametree::store {
namespace {

using etcd::FromGrpc;
using etcd::OutcomeUnknown;
using etcd::PrefixEnd;
using etcd::WatchStream;

class EtcdStore final : public ReplicatedStore {
 public:
  explicit EtcdStore(EtcdOptions options)
      : options_(std::move(options)),
        keys_(options_.prefix),
        guard_key_(keys_.guard),
        frame_prefix_(keys_.frames),
        staging_(options_, keys_, &endpoints_) {
    grpc::ChannelArguments args;
    args.SetMaxReceiveMessageSize(512 << 20);
    args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
    args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 1000);
    args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
    // Notice a member that went silent (partition without a reset) while the watch is open;
    // etcd refuses pings more often than every 5 s (--grpc-keepalive-min-time).
    args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 10000);
    args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 5000);
    args.SetInt(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 0);
    args.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
    for (const std::string& e : options_.endpoints) {
      auto channel = grpc::CreateCustomChannel(e, grpc::InsecureChannelCredentials(), args);
      channels_.push_back(channel);
      endpoints_.names.push_back(e);
      endpoints_.kv.push_back(etcdserverpb::KV::NewStub(channel));
      endpoints_.lease.push_back(etcdserverpb::Lease::NewStub(channel));
      watch_.push_back(etcdserverpb::Watch::NewStub(channel));
      maintenance_.push_back(etcdserverpb::Maintenance::NewStub(channel));
    }
    std::random_device rd;
    replica_id_ = absl::StrCat(absl::Hex((uint64_t{rd()} << 32) | rd(), absl::kZeroPad16));
  }
  ~EtcdStore() override { Stop(); }

  absl::Status Connect() {
    absl::Status last;
    for (size_t i = 0; i < endpoints_.kv.size(); ++i) {
      grpc::ClientContext ctx;
      ctx.set_deadline(absl::ToChronoTime(absl::Now() + options_.request_timeout));
      etcdserverpb::StatusResponse resp;
      grpc::Status s = maintenance_[i]->Status(&ctx, etcdserverpb::StatusRequest(), &resp);
      if (s.ok()) {
        endpoints_.current.store(i);
        follower_current_.store(i);
        return absl::OkStatus();
      }
      last = FromGrpc(s, absl::StrCat("status of ", options_.endpoints[i]));
    }
    return absl::UnavailableError(
        absl::StrCat("no etcd endpoint of '", Describe(), "' answers: ", last.message()));
  }

  absl::StatusOr<PersistedState> Load() override {
    FRAMETREE_ASSIGN_OR_RETURN(Loaded loaded, RangeAll());
    absl::MutexLock lock(&mu_);
    guard_revision_ = loaded.guard_revision;
    watch_from_ = loaded.header_revision + 1;
    // Every replica of the prefix shares its history (and etcd's revisions number it).
    loaded.state.incarnation = absl::StrCat("etcd:", options_.prefix);
    return std::move(loaded.state);
  }

  std::string Describe() const override {
    return absl::StrCat("etcd://", absl::StrJoin(options_.endpoints, ","), options_.prefix);
  }

  absl::Status Start(FrameTree* tree, int max_frames, std::function<void()> on_applied) override {
    tree_ = tree;
    max_frames_ = max_frames;
    on_applied_ = std::move(on_applied);
    follower_ = std::thread([this] { RunFollower(); });
    committer_ = std::thread([this] { RunCommitter(); });
    housekeeper_ = std::thread([this] { RunHousekeeping(); });
    return absl::OkStatus();
  }

  void Queue(WriteJob job) override { queue_.Push(std::move(job), /*may_lead=*/false); }

  void SubmitExpiry(TimeNs now_ns) override {
    queue_.Push(WriteJob{true, now_ns, {}, nullptr, nullptr}, /*may_lead=*/false);
  }

  // Bounded: each queued write gives up after write_timeout.
  void Flush() override { queue_.Flush(options_.write_timeout + absl::Seconds(1)); }

  void Stop() override {
    {
      absl::MutexLock lock(&mu_);
      if (stopping_) return;
      stopping_ = true;
      if (watch_ctx_ != nullptr) watch_ctx_->TryCancel();
    }
    staging_.Cancel();
    queue_.Stop();
    if (committer_.joinable()) committer_.join();
    if (follower_.joinable()) follower_.join();
    if (housekeeper_.joinable()) housekeeper_.join();
  }

  bool caught_up() const override {
    absl::MutexLock lock(&mu_);
    return caught_up_;
  }
  int64_t reloads() const override {
    absl::MutexLock lock(&mu_);
    return reloads_;
  }

 private:
  using Loaded = etcd::Loaded;

  // The endpoint writes and loads use; the follower keeps its own (follower_current_), so a
  // silent endpoint stalls one of them at a time.
  size_t Index() const { return endpoints_.Index(); }
  void Rotate() { endpoints_.Rotate(); }
  void SetDeadline(grpc::ClientContext* ctx) const {
    ctx->set_deadline(absl::ToChronoTime(absl::Now() + options_.request_timeout));
  }
  void SetTxnDeadline(grpc::ClientContext* ctx) const {
    ctx->set_deadline(absl::ToChronoTime(absl::Now() + options_.txn_timeout));
  }

  // LoadPrefix (etcd_load.h), trying each endpoint.
  absl::StatusOr<Loaded> RangeAll() {
    absl::Status last = absl::UnavailableError("no endpoint");
    for (size_t attempt = 0; attempt < 2 * endpoints_.kv.size(); ++attempt) {
      const size_t i = Index();
      absl::StatusOr<Loaded> out = etcd::LoadPrefix(
          endpoints_.kv[i].get(), keys_, options_,
          [&](const std::string& id, int64_t rev, std::vector<StagedRecord>* out, int64_t* chunks) {
            return staging_.ReadRecords(i, id, rev, out, chunks);
          });
      if (out.ok() || absl::IsDataLoss(out.status())) return out;
      last = out.status();
      Rotate();
    }
    return absl::UnavailableError(absl::StrCat("cannot load '", Describe(), "': ", last.message()));
  }

  // ---- the follower: applies the guard key's changes in order ------------------------------

  void RunFollower() {
    while (true) {
      {
        absl::MutexLock lock(&mu_);
        if (stopping_) return;
      }
      absl::Status s = WatchOnce();
      {
        absl::MutexLock lock(&mu_);
        caught_up_ = false;
        if (stopping_) return;
      }
      if (absl::IsOutOfRange(s)) {  // compacted past us: reload
        if (absl::Status r = Reload(); !r.ok()) {
          absl::SleepFor(absl::Milliseconds(200));
        }
        continue;
      }
      follower_current_.fetch_add(1);
      absl::SleepFor(absl::Milliseconds(100));
    }
  }

  absl::Status Reload() {
    FRAMETREE_ASSIGN_OR_RETURN(Loaded loaded, RangeAll());
    absl::MutexLock apply(&apply_mu_);
    {
      absl::MutexLock lock(&mu_);
      ++reloads_;  // counted before the tree shows the reloaded revision
    }
    FRAMETREE_RETURN_IF_ERROR(
        tree_->Reset(loaded.state.revision, loaded.state.commit_time_ns, loaded.state.frames));
    {
      absl::MutexLock lock(&mu_);
      guard_revision_ = loaded.guard_revision;
      watch_from_ = loaded.header_revision + 1;
    }
    if (on_applied_) on_applied_();
    return absl::OkStatus();
  }

  // One watch stream until it ends: OUT_OF_RANGE when compaction overtook it.
  absl::Status WatchOnce() {
    const size_t i = follower_current_.load() % endpoints_.kv.size();
    grpc::ClientContext ctx;
    ctx.AddMetadata("hasleader", "true");
    int64_t from;
    {
      absl::MutexLock lock(&mu_);
      if (stopping_) return absl::CancelledError("stopping");
      watch_ctx_ = &ctx;
      from = watch_from_;
    }
    struct Clear {
      EtcdStore* self;
      ~Clear() {
        absl::MutexLock lock(&self->mu_);
        self->watch_ctx_ = nullptr;
      }
    } clear{this};
    etcdserverpb::WatchRequest req;
    req.mutable_create_request()->set_key(guard_key_);
    req.mutable_create_request()->set_start_revision(from);
    auto stream = std::make_unique<WatchStream>(watch_[i].get(), &ctx, std::move(req));
    etcdserverpb::WatchResponse resp;
    int64_t catch_up_to = -1;
    while (stream->Read(&resp)) {
      if (resp.compact_revision() != 0) {
        ctx.TryCancel();
        return absl::OutOfRangeError(
            absl::StrCat("compacted at ", resp.compact_revision(), ", watching from ", from));
      }
      if (resp.canceled()) {
        ctx.TryCancel();
        return absl::UnavailableError(absl::StrCat("watch canceled: ", resp.cancel_reason()));
      }
      if (resp.created()) {
        // Caught up once the guard's current mod_revision is applied.
        absl::StatusOr<int64_t> now = GuardModRevision(i);
        if (!now.ok()) {
          ctx.TryCancel();
          return now.status();
        }
        catch_up_to = *now;
      }
      for (const mvccpb::Event& e : resp.events()) {
        if (absl::Status s = ApplyEvent(i, e); !s.ok()) {
          ctx.TryCancel();
          return s;
        }
      }
      if (catch_up_to >= 0) {
        absl::MutexLock lock(&mu_);
        if (guard_revision_ >= catch_up_to) caught_up_ = true;
      }
    }
    return FromGrpc(stream->Finish(), "watch ended");
  }

  absl::StatusOr<int64_t> GuardModRevision(size_t i) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    etcdserverpb::RangeRequest req;
    req.set_key(guard_key_);
    req.set_keys_only(true);
    etcdserverpb::RangeResponse resp;
    grpc::Status s = endpoints_.kv[i]->Range(&ctx, req, &resp);
    if (!s.ok()) return FromGrpc(s, "range of the guard");
    return resp.kvs().empty() ? 0 : resp.kvs(0).mod_revision();
  }

  absl::Status ApplyEvent(size_t i, const mvccpb::Event& e) {
    const int64_t rev = e.kv().mod_revision();
    if (e.type() == mvccpb::Event::DELETE) {
      // Someone deleted the guard (the prefix was wiped): start over from what is there.
      absl::MutexLock lock(&mu_);
      watch_from_ = rev;
      return absl::OutOfRangeError("the guard key was deleted");
    }
    {
      absl::MutexLock lock(&mu_);
      if (rev <= guard_revision_) {
        watch_from_ = std::max(watch_from_, rev + 1);
        return absl::OkStatus();  // already applied (a reconnect overlap)
      }
    }
    FRAMETREE_ASSIGN_OR_RETURN(GuardValue g, DecodeGuardValue(e.kv().value()));
    if (g.pointer) {
      // A staged batch: its ops as they were at its revision (deleted by its fold later).
      absl::Status s = staging_.ReadOps(i, g, rev, &g.event.batch.ops);
      if (absl::IsDataLoss(s)) {
        absl::MutexLock lock(&mu_);
        watch_from_ = rev;
        return absl::OutOfRangeError(s.message());  // reload rather than diverge
      }
      FRAMETREE_RETURN_IF_ERROR(s);
    }
    bool applied = false;
    if (!g.fence) {
      g.event.revision = rev;
      absl::MutexLock apply(&apply_mu_);
      if (absl::Status s = tree_->Replay(g.event, /*allow_gap=*/true); !s.ok()) {
        // Cannot happen while every writer validates before committing; reload rather than
        // diverge.
        absl::MutexLock lock(&mu_);
        watch_from_ = rev;
        return absl::OutOfRangeError(absl::StrCat("replaying revision ", rev, ": ", s.message()));
      }
      applied = true;
    }
    {
      absl::MutexLock lock(&mu_);
      guard_revision_ = rev;
      watch_from_ = rev + 1;
      recent_[g.write_id] = rev;
      recent_order_.push_back(g.write_id);
      while (recent_order_.size() > 4096) {
        recent_.erase(recent_order_.front());
        recent_order_.pop_front();
      }
    }
    if (applied && on_applied_) on_applied_();
    return absl::OkStatus();
  }

  // Waits (bounded) until the follower has applied guard revision `rev`.
  bool AwaitGuard(int64_t rev, absl::Time deadline) {
    absl::MutexLock lock(&mu_);
    struct Arg {
      EtcdStore* self;
      int64_t rev;
    } arg{this, rev};
    return mu_.AwaitWithDeadline(absl::Condition(
                                     +[](Arg* a) ABSL_NO_THREAD_SAFETY_ANALYSIS {
                                       return a->self->guard_revision_ >= a->rev ||
                                              a->self->stopping_;
                                     },
                                     &arg),
                                 deadline) &&
           guard_revision_ >= rev;
  }

  // Folds what a replica that died left committed and deletes abandoned staged batches
  // (etcd_staging.h): at start, then every stage_ttl.
  void RunHousekeeping() {
    while (true) {
      staging_.Housekeep(absl::Now() + options_.txn_timeout).IgnoreError();
      absl::MutexLock lock(&mu_);
      if (mu_.AwaitWithTimeout(absl::Condition(&stopping_), options_.stage_ttl)) return;
    }
  }

  // ---- the committer ----------------------------------------------------------------------

  // One job at a time (each is its own etcd transaction); once stopping, what is still queued
  // is answered UNAVAILABLE.
  void RunCommitter() {
    std::vector<WriteJob> jobs;
    while (queue_.TakeToCommit(&jobs)) {
      for (WriteJob& job : jobs) {
        bool stopping;
        {
          absl::MutexLock lock(&mu_);
          stopping = stopping_;
        }
        absl::StatusOr<std::shared_ptr<const ChangeEvent>> result =
            stopping ? absl::UnavailableError("server shutting down") : Commit(job);
        if (job.done) job.done(std::move(result));
        if (unfolded_.has_value()) {
          // If etcd fails here, whoever writes next (or housekeeping) folds it.
          staging_.Fold(unfolded_->first, unfolded_->second, absl::Now() + options_.write_timeout)
              .IgnoreError();
          unfolded_.reset();
        }
      }
      queue_.Answered(static_cast<int64_t>(jobs.size()));
      jobs.clear();
    }
  }

  // What a job commits: one Txn (a small batch), or a batch to stage (etcd_staging.h); neither
  // for an expiry with nothing to expire.
  struct Built {
    std::optional<etcdserverpb::TxnRequest> txn;
    std::shared_ptr<const ChangeEvent> event;  // set for a batch to stage
    std::vector<StagedRecord> records;         // its changed frames after it
  };

  // Stages the job on the applied tree, builds what it commits, and forgets the staged
  // revision. `*guard` gets the guard revision it is staged on, `*refused` the detail of the
  // tree's refusal.
  absl::StatusOr<Built> BuildTxn(const WriteJob& job, const std::string& write_id, int64_t* guard,
                                 ErrorDetail* refused) {
    absl::MutexLock apply(&apply_mu_);
    {
      absl::MutexLock lock(&mu_);
      *guard = guard_revision_;
    }
    // A copy of the batch as given: the check completes it on this base, every re-stage anew.
    absl::StatusOr<std::shared_ptr<const ChangeEvent>> event =
        job.expiry ? tree_->StageExpiry(job.now_ns)
                   : StageWrite(*tree_, job.batch, job.check, max_frames_, refused);
    if (!event.ok()) return event.status();
    Built out;
    if (*event == nullptr) return out;
    // The staged snapshot is read while the revision is still staged: discarding it undoes
    // the in-place sample appends that snapshot shares with the tree (the fast path), after
    // which it would show the frames' previous newest samples.
    std::shared_ptr<const Snapshot> after = tree_->staged_snapshot();
    absl::Cleanup discard = [this] { tree_->DiscardStaged(); };
    std::set<std::string> done;
    for (const FrameChange& change : (*event)->changes) {
      if (!done.insert(change.frame).second) continue;
      absl::StatusOr<FrameRecord> record = after->GetFrame(change.frame, /*with_samples=*/false);
      out.records.push_back(StagedRecord{change.frame, std::nullopt});
      if (record.ok()) {
        out.records.back().value = EncodeFrameValue(*record, after->NewestSample(change.frame));
      }
    }
    // One key per changed frame plus the guard within --max-txn-ops, the whole within
    // --max-request-bytes: one Txn. Else the batch is staged.
    if (static_cast<int>(out.records.size()) + 1 <= options_.max_txn_ops) {
      etcdserverpb::TxnRequest txn =
          staging_.BatchTxn(*guard, EncodeBatchValue(**event, write_id), out.records);
      if (static_cast<int64_t>(txn.ByteSizeLong()) + 512 <= options_.max_request_bytes) {
        out.txn = std::move(txn);
        out.records.clear();
        return out;
      }
    }
    out.event = *event;
    return out;
  }

  // A batch too big for one Txn: staged, committed by its pointer, folded. The revision it
  // committed at, or nullopt when it must be staged again (the guard moved, a marker had to be
  // folded first, its lease ran out, or it provably did not commit).
  absl::StatusOr<std::optional<int64_t>> CommitStaged(const WriteJob& job, const Built& built,
                                                      const std::string& write_id, int64_t guard,
                                                      absl::Time deadline, absl::Status* last) {
    staging_.Housekeep(deadline).IgnoreError();  // a marker left by a dead replica, garbage
    const std::string id = absl::StrCat(replica_id_, "-", write_seq_, "-", ++stage_seq_);
    FRAMETREE_ASSIGN_OR_RETURN(etcd::StagedBatch staged,
                               staging_.Stage(id, *built.event, built.records, deadline));
    etcdserverpb::TxnRequest txn = staging_.CommitTxn(
        staged, EncodePointerValue(*built.event, write_id, id, staged.op_chunks, staged.op_count),
        guard);
    grpc::ClientContext ctx;
    SetTxnDeadline(&ctx);
    etcdserverpb::TxnResponse resp;
    grpc::Status s = endpoints_.kv[Index()]->Txn(&ctx, txn, &resp);
    std::optional<int64_t> committed;
    if (s.ok() && resp.succeeded()) {
      committed = resp.header().revision();
    } else if (s.ok()) {
      staging_.Discard(staged, deadline);
      const int64_t moved = staging_.AfterFailedTxn(resp, guard, deadline);
      if (job.expiry) return std::optional<int64_t>(-1);
      AwaitGuard(moved, std::min(deadline, absl::Now() + absl::Seconds(5)));
      return std::optional<int64_t>();
    } else if (!OutcomeUnknown(s)) {
      staging_.Discard(staged, deadline);
      return FromGrpc(s, "txn of a staged batch");
    } else {
      *last = FromGrpc(s, "txn of a staged batch");
      Rotate();
      FRAMETREE_ASSIGN_OR_RETURN(committed, Resolve(write_id, guard, deadline));
      if (!committed) {
        staging_.Discard(staged, deadline);
        return std::optional<int64_t>();
      }
    }
    // Folded once the write is answered (RunCommitter), before the next one.
    unfolded_ = std::make_pair(id, *committed);
    return committed;
  }

  absl::StatusOr<std::shared_ptr<const ChangeEvent>> EventAt(int64_t rev) {
    absl::StatusOr<std::shared_ptr<const Snapshot>> snap = tree_->SnapshotAt(rev);
    if (snap.ok() && (*snap)->revision() == rev && (*snap)->event() != nullptr) {
      return (*snap)->event();
    }
    // Applied, but already out of the retained window, or a reload replaced it: answer with
    // the revision alone.
    auto event = std::make_shared<ChangeEvent>();
    event->revision = rev;
    return std::shared_ptr<const ChangeEvent>(std::move(event));
  }

  absl::StatusOr<std::shared_ptr<const ChangeEvent>> Commit(const WriteJob& job) {
    const absl::Time deadline = absl::Now() + options_.write_timeout;
    const std::string write_id = absl::StrCat(replica_id_, ":", ++write_seq_);
    absl::Status last = absl::UnavailableError("not attempted");
    while (absl::Now() < deadline) {
      {
        absl::MutexLock lock(&mu_);
        if (stopping_) return absl::UnavailableError("server shutting down");
      }
      int64_t guard = 0;
      ErrorDetail refused;
      absl::StatusOr<Built> txn = BuildTxn(job, write_id, &guard, &refused);
      if (!txn.ok()) {
        // The refusal that stands is answered with its detail.
        const auto refuse = [&] {
          if (job.detail != nullptr) *job.detail = std::move(refused);
          return txn.status();
        };
        if (absl::IsResourceExhausted(txn.status())) return refuse();
        // The batch may only have failed against a stale tree (a parent another replica just
        // created, a compare-and-set naming a revision not applied here yet): if etcd holds a
        // newer revision, catch up and stage again; else the error stands.
        absl::StatusOr<int64_t> newest = GuardModRevision(Index());
        if (newest.ok() && *newest > guard &&
            AwaitGuard(*newest, std::min(deadline, absl::Now() + absl::Seconds(5)))) {
          continue;
        }
        return refuse();
      }
      if (txn->event != nullptr) {
        absl::StatusOr<std::optional<int64_t>> rev =
            CommitStaged(job, *txn, write_id, guard, deadline, &last);
        if (!rev.ok()) return rev.status();
        if (!rev->has_value()) continue;
        if (**rev < 0) return std::shared_ptr<const ChangeEvent>();  // an expiry that lost
        if (!AwaitGuard(**rev, deadline)) {
          return absl::DeadlineExceededError(absl::StrCat(
              "committed at revision ", **rev, " but this replica has not applied it yet"));
        }
        return EventAt(**rev);
      }
      if (!txn->txn.has_value()) return std::shared_ptr<const ChangeEvent>();
      grpc::ClientContext ctx;
      SetTxnDeadline(&ctx);
      etcdserverpb::TxnResponse resp;
      grpc::Status s = endpoints_.kv[Index()]->Txn(&ctx, *txn->txn, &resp);
      if (s.ok() && resp.succeeded()) {
        const int64_t rev = resp.header().revision();
        if (!AwaitGuard(rev, deadline)) {
          return absl::DeadlineExceededError(absl::StrCat(
              "committed at revision ", rev, " but this replica has not applied it yet"));
        }
        return EventAt(rev);
      }
      if (s.ok()) {
        // The guard moved (another replica committed first), or a staged batch had to be folded
        // first. Catch up, then stage again (a compare-and-set then fails with ABORTED against
        // the newer revision).
        const int64_t moved = staging_.AfterFailedTxn(resp, guard, deadline);
        if (job.expiry) return std::shared_ptr<const ChangeEvent>();
        AwaitGuard(moved, std::min(deadline, absl::Now() + absl::Seconds(5)));
        continue;
      }
      if (absl::StatusCode(s.error_code()) == absl::StatusCode::kInvalidArgument ||
          absl::StatusCode(s.error_code()) == absl::StatusCode::kResourceExhausted) {
        return FromGrpc(s, "txn");  // e.g. etcd's own, smaller limits
      }
      last = FromGrpc(s, "txn");
      if (!OutcomeUnknown(s)) return last;
      Rotate();
      // The Txn may or may not have committed: resolve it against the guard key.
      absl::StatusOr<std::optional<int64_t>> resolved = Resolve(write_id, guard, deadline);
      if (!resolved.ok()) return resolved.status();
      if (resolved->has_value()) {
        if (!AwaitGuard(**resolved, deadline)) {
          return absl::DeadlineExceededError(absl::StrCat(
              "committed at revision ", **resolved, " but this replica has not applied it yet"));
        }
        return EventAt(**resolved);
      }
      // Proven not committed: try again (staged afresh on the newer tree).
    }
    return absl::UnavailableError(absl::StrCat("the write did not commit within ",
                                               absl::FormatDuration(options_.write_timeout), ": ",
                                               last.message()));
  }

  // After a Txn with an unknown outcome (compare guard == `guard`): the revision it committed
  // at, or nullopt if it provably never will.
  absl::StatusOr<std::optional<int64_t>> Resolve(const std::string& write_id, int64_t guard,
                                                 absl::Time deadline) {
    absl::Status last;
    while (absl::Now() < deadline) {
      {
        absl::MutexLock lock(&mu_);
        if (stopping_) break;
        if (auto it = recent_.find(write_id); it != recent_.end()) return std::optional(it->second);
        if (guard_revision_ > guard) {
          // The guard moved past the write's compare; the follower has applied the first
          // change after it, and that was not this write: it can never commit.
          return std::optional<int64_t>();
        }
      }
      int64_t tree_revision;
      TimeNs commit_time;
      {
        absl::MutexLock apply(&apply_mu_);
        std::shared_ptr<const Snapshot> snap = tree_->snapshot();
        tree_revision = snap->revision();
        commit_time = snap->commit_time_ns();
      }
      etcdserverpb::TxnRequest fence;
      etcdserverpb::Compare* cmp = fence.add_compare();
      cmp->set_result(etcdserverpb::Compare::EQUAL);
      cmp->set_target(etcdserverpb::Compare::MOD);
      cmp->set_key(guard_key_);
      cmp->set_mod_revision(guard);
      etcdserverpb::PutRequest* put = fence.add_success()->mutable_request_put();
      put->set_key(guard_key_);
      put->set_value(EncodeFenceValue(write_id + "/fence", tree_revision, commit_time));
      fence.add_failure()->mutable_request_range()->set_key(guard_key_);
      grpc::ClientContext ctx;
      SetTxnDeadline(&ctx);
      etcdserverpb::TxnResponse resp;
      grpc::Status s = endpoints_.kv[Index()]->Txn(&ctx, fence, &resp);
      if (!s.ok()) {
        last = FromGrpc(s, "fence txn");
        Rotate();
        absl::SleepFor(absl::Milliseconds(100));
        continue;
      }
      const int64_t moved =
          resp.succeeded()
              ? resp.header().revision()
              : (resp.responses_size() > 0 && resp.responses(0).response_range().kvs_size() > 0
                     ? resp.responses(0).response_range().kvs(0).mod_revision()
                     : guard + 1);
      // Either way the follower decides once it has applied `moved`.
      AwaitGuard(moved, deadline);
    }
    return absl::UnavailableError(absl::StrCat(
        "etcd unreachable: whether the write committed is unknown (", last.message(), ")"));
  }

  const EtcdOptions options_;
  const etcd::Keys keys_;
  const std::string guard_key_;
  const std::string frame_prefix_;
  std::string replica_id_;
  std::vector<std::shared_ptr<grpc::Channel>> channels_;
  etcd::Endpoints endpoints_;
  std::vector<std::unique_ptr<etcdserverpb::Watch::Stub>> watch_;
  std::vector<std::unique_ptr<etcdserverpb::Maintenance::Stub>> maintenance_;
  etcd::Staging staging_;
  std::atomic<size_t> follower_current_{0};

  FrameTree* tree_ = nullptr;
  int max_frames_ = 1'000'000;
  std::function<void()> on_applied_;
  int64_t write_seq_ = 0;  // committer thread only
  int64_t stage_seq_ = 0;  // committer thread only
  // A staged batch committed by this replica, to fold (committer thread only).
  std::optional<std::pair<std::string, int64_t>> unfolded_;

  absl::Mutex apply_mu_;  // the follower's Replay/Reset vs the committer's Stage/Discard

  mutable absl::Mutex mu_;
  int64_t guard_revision_ ABSL_GUARDED_BY(mu_) = 0;  // the last guard revision applied
  int64_t watch_from_ ABSL_GUARDED_BY(mu_) = 1;
  bool caught_up_ ABSL_GUARDED_BY(mu_) = false;
  int64_t reloads_ ABSL_GUARDED_BY(mu_) = 0;
  std::map<std::string, int64_t> recent_ ABSL_GUARDED_BY(mu_);  // write id -> revision
  std::deque<std::string> recent_order_ ABSL_GUARDED_BY(mu_);
  grpc::ClientContext* watch_ctx_ ABSL_GUARDED_BY(mu_) = nullptr;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  WriteQueue queue_{WriteQueue::Options{/*max_group=*/1, /*max_leader_ops=*/0,
                                        /*coalesce_expiries=*/true}};
  std::thread follower_;
  std::thread committer_;
  std::thread housekeeper_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<ReplicatedStore>> OpenEtcdStore(const EtcdOptions& options) {
  auto store = std::make_unique<EtcdStore>(options);
  FRAMETREE_RETURN_IF_ERROR(store->Connect());
  return std::unique_ptr<ReplicatedStore>(std::move(store));
}

}  // namespace frametree::store
