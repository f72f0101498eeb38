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
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/synchronization/mutex.h"
#include "etcd/rpc.grpc.pb.h"
#include "frametree/core/status_macros.h"
#include "store/etcd_grpc.h"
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
  explicit EtcdStore(EtcdOptions options) : options_(std::move(options)) {
    guard_key_ = options_.prefix + "/guard";
    frame_prefix_ = options_.prefix + "/f/";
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
      kv_.push_back(etcdserverpb::KV::NewStub(channel));
      watch_.push_back(etcdserverpb::Watch::NewStub(channel));
      maintenance_.push_back(etcdserverpb::Maintenance::NewStub(channel));
    }
    std::random_device rd;
    replica_id_ = absl::StrCat(absl::Hex((uint64_t{rd()} << 32) | rd(), absl::kZeroPad16));
  }
  ~EtcdStore() override { Stop(); }

  absl::Status Connect() {
    absl::Status last;
    for (size_t i = 0; i < kv_.size(); ++i) {
      grpc::ClientContext ctx;
      ctx.set_deadline(absl::ToChronoTime(absl::Now() + options_.request_timeout));
      etcdserverpb::StatusResponse resp;
      grpc::Status s = maintenance_[i]->Status(&ctx, etcdserverpb::StatusRequest(), &resp);
      if (s.ok()) {
        current_.store(i);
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
    queue_.Stop();
    if (committer_.joinable()) committer_.join();
    if (follower_.joinable()) follower_.join();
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
  struct Loaded {
    PersistedState state;
    int64_t header_revision = 0;
    int64_t guard_revision = 0;  // the guard's mod_revision (a fence's is not a tree revision)
  };

  // The endpoint writes and loads use; the follower keeps its own (follower_current_), so a
  // silent endpoint stalls one of them at a time.
  size_t Index() const { return current_.load() % kv_.size(); }
  void Rotate() { current_.fetch_add(1); }
  void SetDeadline(grpc::ClientContext* ctx) const {
    ctx->set_deadline(absl::ToChronoTime(absl::Now() + options_.request_timeout));
  }
  void SetTxnDeadline(grpc::ClientContext* ctx) const {
    ctx->set_deadline(absl::ToChronoTime(absl::Now() + options_.txn_timeout));
  }

  // A consistent (linearizable) Range of the whole prefix at one revision, trying each
  // endpoint.
  absl::StatusOr<Loaded> RangeAll() {
    absl::Status last = absl::UnavailableError("no endpoint");
    for (size_t attempt = 0; attempt < 2 * kv_.size(); ++attempt) {
      const size_t i = Index();
      grpc::ClientContext ctx;
      SetDeadline(&ctx);
      etcdserverpb::RangeRequest req;
      req.set_key(options_.prefix + "/");
      req.set_range_end(PrefixEnd(options_.prefix + "/"));
      etcdserverpb::RangeResponse resp;
      grpc::Status s = kv_[i]->Range(&ctx, req, &resp);
      if (!s.ok()) {
        last = FromGrpc(s, absl::StrCat("range at ", options_.endpoints[i]));
        Rotate();
        continue;
      }
      Loaded out;
      out.header_revision = resp.header().revision();
      for (const mvccpb::KeyValue& kv : resp.kvs()) {
        if (kv.key() == guard_key_) {
          FRAMETREE_ASSIGN_OR_RETURN(GuardValue g, DecodeGuardValue(kv.value()));
          out.guard_revision = kv.mod_revision();
          out.state.revision = g.fence ? g.fence_tree_revision : kv.mod_revision();
          out.state.commit_time_ns = g.fence ? g.fence_commit_time_ns : g.event.commit_time_ns;
        } else if (absl::StartsWith(kv.key(), frame_prefix_)) {
          FRAMETREE_ASSIGN_OR_RETURN(
              FrameRecord r, DecodeFrameValue(kv.key().substr(frame_prefix_.size()), kv.value()));
          r.modified_revision = kv.mod_revision();
          out.state.frames.push_back(std::move(r));
        }
      }
      return out;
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
    const size_t i = follower_current_.load() % kv_.size();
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
        if (absl::Status s = ApplyEvent(e); !s.ok()) {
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
    grpc::Status s = kv_[i]->Range(&ctx, req, &resp);
    if (!s.ok()) return FromGrpc(s, "range of the guard");
    return resp.kvs().empty() ? 0 : resp.kvs(0).mod_revision();
  }

  absl::Status ApplyEvent(const mvccpb::Event& e) {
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
      }
      queue_.Answered(static_cast<int64_t>(jobs.size()));
      jobs.clear();
    }
  }

  // Stages the job on the applied tree, builds its Txn, and forgets the staged revision.
  // Returns the Txn (nullopt: an expiry with nothing to expire) and the guard revision it
  // compares against; `*refused` gets the detail of the tree's refusal.
  absl::StatusOr<std::optional<etcdserverpb::TxnRequest>> BuildTxn(const WriteJob& job,
                                                                   const std::string& write_id,
                                                                   int64_t* guard,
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
    if (*event == nullptr) return std::optional<etcdserverpb::TxnRequest>();
    // The staged snapshot is read while the revision is still staged: discarding it undoes
    // the in-place sample appends that snapshot shares with the tree (the fast path), after
    // which it would show the frames' previous newest samples.
    std::shared_ptr<const Snapshot> after = tree_->staged_snapshot();
    absl::Cleanup discard = [this] { tree_->DiscardStaged(); };
    etcdserverpb::TxnRequest txn;
    etcdserverpb::Compare* cmp = txn.add_compare();
    cmp->set_result(etcdserverpb::Compare::EQUAL);
    cmp->set_target(etcdserverpb::Compare::MOD);
    cmp->set_key(guard_key_);
    cmp->set_mod_revision(*guard);
    etcdserverpb::PutRequest* guard_put = txn.add_success()->mutable_request_put();
    guard_put->set_key(guard_key_);
    guard_put->set_value(EncodeBatchValue(**event, write_id));
    std::set<std::string> done;
    for (const FrameChange& change : (*event)->changes) {
      if (!done.insert(change.frame).second) continue;
      absl::StatusOr<FrameRecord> record = after->GetFrame(change.frame, /*with_samples=*/false);
      if (!record.ok()) {
        txn.add_success()->mutable_request_delete_range()->set_key(frame_prefix_ + change.frame);
      } else {
        etcdserverpb::PutRequest* put = txn.add_success()->mutable_request_put();
        put->set_key(frame_prefix_ + change.frame);
        put->set_value(EncodeFrameValue(*record, after->NewestSample(change.frame)));
      }
    }
    txn.add_failure()->mutable_request_range()->set_key(guard_key_);
    if (txn.success_size() > options_.max_txn_ops) {
      return absl::ResourceExhaustedError(absl::StrCat(
          "the batch changes ", txn.success_size() - 1,
          " frames; the etcd store writes one key per changed frame plus one, and etcd allows ",
          options_.max_txn_ops, " operations per transaction (--max-txn-ops): split the batch"));
    }
    const int64_t bytes = static_cast<int64_t>(txn.ByteSizeLong());
    if (bytes + 512 > options_.max_request_bytes) {
      return absl::ResourceExhaustedError(absl::StrCat(
          "the batch needs an etcd transaction of ", bytes, " bytes; etcd accepts at most ",
          options_.max_request_bytes, " bytes per request (--max-request-bytes): split the batch"));
    }
    return std::optional<etcdserverpb::TxnRequest>(std::move(txn));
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
      absl::StatusOr<std::optional<etcdserverpb::TxnRequest>> txn =
          BuildTxn(job, write_id, &guard, &refused);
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
      if (!txn->has_value()) return std::shared_ptr<const ChangeEvent>();
      grpc::ClientContext ctx;
      SetTxnDeadline(&ctx);
      etcdserverpb::TxnResponse resp;
      grpc::Status s = kv_[Index()]->Txn(&ctx, **txn, &resp);
      if (s.ok() && resp.succeeded()) {
        const int64_t rev = resp.header().revision();
        if (!AwaitGuard(rev, deadline)) {
          return absl::DeadlineExceededError(absl::StrCat(
              "committed at revision ", rev, " but this replica has not applied it yet"));
        }
        return EventAt(rev);
      }
      if (s.ok()) {
        // The guard moved: another replica committed first. Catch up, then stage again (a
        // compare-and-set then fails with ABORTED against the newer revision).
        int64_t moved = guard + 1;
        if (resp.responses_size() > 0 && resp.responses(0).response_range().kvs_size() > 0) {
          moved = resp.responses(0).response_range().kvs(0).mod_revision();
        }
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
      grpc::Status s = kv_[Index()]->Txn(&ctx, fence, &resp);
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
  std::string guard_key_;
  std::string frame_prefix_;
  std::string replica_id_;
  std::vector<std::shared_ptr<grpc::Channel>> channels_;
  std::vector<std::unique_ptr<etcdserverpb::KV::Stub>> kv_;
  std::vector<std::unique_ptr<etcdserverpb::Watch::Stub>> watch_;
  std::vector<std::unique_ptr<etcdserverpb::Maintenance::Stub>> maintenance_;
  std::atomic<size_t> current_{0};
  std::atomic<size_t> follower_current_{0};

  FrameTree* tree_ = nullptr;
  int max_frames_ = 1'000'000;
  std::function<void()> on_applied_;
  int64_t write_seq_ = 0;  // committer thread only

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
};

}  // namespace

absl::StatusOr<std::unique_ptr<ReplicatedStore>> OpenEtcdStore(const EtcdOptions& options) {
  auto store = std::make_unique<EtcdStore>(options);
  FRAMETREE_RETURN_IF_ERROR(store->Connect());
  return std::unique_ptr<ReplicatedStore>(std::move(store));
}

absl::StatusOr<std::unique_ptr<Store>> OpenAnyStore(const std::string& spec) {
  if (!absl::StartsWith(spec, "etcd://")) {
    FRAMETREE_ASSIGN_OR_RETURN(std::unique_ptr<LocalStore> local, OpenStore(spec));
    return std::make_unique<Store>(std::move(local));
  }
  FRAMETREE_ASSIGN_OR_RETURN(EtcdOptions options, ParseEtcdSpec(spec));
  FRAMETREE_ASSIGN_OR_RETURN(std::unique_ptr<ReplicatedStore> store, OpenEtcdStore(options));
  return std::make_unique<Store>(std::move(store));
}

}  // namespace frametree::store
