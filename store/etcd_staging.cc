#include "store/etcd_staging.h"

#include <algorithm>
#include <set>
#include <thread>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/synchronization/mutex.h"
#include "frametree/core/status_macros.h"
#include "store/etcd_grpc.h"

namespace frametree::store::etcd {
namespace {

std::string ChunkKey(const std::string& chunks, char kind, int64_t i) {
  return absl::StrFormat("%s%c/%06d", chunks, kind, i);
}

std::string OpName(const FrameOp& op) {
  return std::visit([](const auto& o) { return o.name; }, op);
}

etcdserverpb::Compare* Require(etcdserverpb::TxnRequest* txn, const std::string& key,
                               etcdserverpb::Compare::CompareResult result, int64_t version) {
  etcdserverpb::Compare* cmp = txn->add_compare();
  cmp->set_result(result);
  cmp->set_target(etcdserverpb::Compare::VERSION);
  cmp->set_key(key);
  cmp->set_version(version);
  return cmp;
}

// Runs fn(0..n-1) on up to 8 threads; the first error.
absl::Status ForEach(size_t n, const std::function<absl::Status(size_t)>& fn) {
  std::atomic<size_t> next{0};
  absl::Mutex mu;
  absl::Status first;
  const auto work = [&] {
    for (size_t k; (k = next.fetch_add(1)) < n;) {
      absl::Status s = fn(k);
      absl::MutexLock lock(&mu);
      if (!s.ok() && first.ok()) first = std::move(s);
    }
  };
  std::vector<std::thread> threads;
  for (size_t t = 1; t < std::min<size_t>(n, 8); ++t) threads.emplace_back(work);
  work();
  for (std::thread& t : threads) t.join();
  return first;
}

}  // namespace

Keys::Keys(const std::string& prefix)
    : guard(prefix + "/guard"),
      frames(prefix + "/f/"),
      staged(prefix + "/s/"),
      staging(prefix + "/st/"),
      committed(prefix + "/c/") {}

absl::StatusOr<int64_t> RangePaged(etcdserverpb::KV::Stub* kv, const std::string& key,
                                   const std::string& end, int64_t revision, int64_t limit,
                                   bool keys_only, absl::Duration timeout,
                                   const std::function<absl::Status(const mvccpb::KeyValue&)>& fn) {
  std::string from = key;
  while (true) {
    grpc::ClientContext ctx;
    ctx.set_deadline(absl::ToChronoTime(absl::Now() + timeout));
    etcdserverpb::RangeRequest req;
    req.set_key(from);
    req.set_range_end(end);
    req.set_limit(limit);
    req.set_revision(revision);
    req.set_keys_only(keys_only);
    etcdserverpb::RangeResponse resp;
    grpc::Status s = kv->Range(&ctx, req, &resp);
    if (!s.ok()) return FromGrpc(s, absl::StrCat("range of ", key));
    if (revision == 0) revision = resp.header().revision();
    for (const mvccpb::KeyValue& k : resp.kvs()) {
      if (absl::Status st = fn(k); !st.ok()) return st;
    }
    if (!resp.more() || resp.kvs().empty()) return revision;
    from = resp.kvs(resp.kvs_size() - 1).key() + std::string(1, '\0');
  }
}

grpc::Status Staging::Retry(absl::Time deadline,
                            const std::function<grpc::Status(size_t, grpc::ClientContext*)>& call) {
  grpc::Status s(grpc::StatusCode::DEADLINE_EXCEEDED,
                 "no attempt: past the deadline, or the store is stopping");
  while (absl::Now() < deadline && !cancelled_) {
    grpc::ClientContext ctx;
    ctx.set_deadline(absl::ToChronoTime(std::min(deadline, absl::Now() + options_.txn_timeout)));
    s = call(endpoints_->Index(), &ctx);
    if (s.ok() || !OutcomeUnknown(s)) return s;
    endpoints_->Rotate();
    absl::SleepFor(absl::Milliseconds(50));
  }
  return s;
}

absl::StatusOr<StagedBatch> Staging::Stage(const std::string& id, const ChangeEvent& event,
                                           const std::vector<StagedRecord>& records,
                                           absl::Time deadline) {
  StagedBatch out;
  out.id = id;
  // The lease first: chunks put after it are never garbage while it lives.
  etcdserverpb::LeaseGrantRequest grant;
  grant.set_ttl(std::max<int64_t>(2, absl::ToInt64Seconds(options_.stage_ttl)));
  etcdserverpb::LeaseGrantResponse granted;
  grpc::Status s = Retry(deadline, [&](size_t i, grpc::ClientContext* ctx) {
    return endpoints_->lease[i]->LeaseGrant(ctx, grant, &granted);
  });
  if (!s.ok()) return FromGrpc(s, "lease grant for a staged batch");
  out.lease = granted.id();
  const auto put = [&](const std::string& key, const std::string& value, int64_t lease) {
    etcdserverpb::PutRequest req;
    req.set_key(key);
    req.set_value(value);
    req.set_lease(lease);
    etcdserverpb::PutResponse resp;
    grpc::Status ps = Retry(deadline, [&](size_t i, grpc::ClientContext* ctx) {
      return endpoints_->kv[i]->Put(ctx, req, &resp);
    });
    return ps.ok() ? absl::OkStatus() : FromGrpc(ps, absl::StrCat("put of ", key));
  };
  if (absl::Status ps = put(keys_.staging + id, "", out.lease); !ps.ok()) return ps;
  const std::string chunks = keys_.Chunks(id);
  const int64_t budget = chunk_bytes();
  std::vector<std::pair<std::string, std::string>> puts;  // key, value

  std::vector<FrameOp> ops;
  int64_t bytes = 0;
  const auto flush_ops = [&] {
    if (ops.empty()) return;
    puts.emplace_back(ChunkKey(chunks, 'o', out.op_chunks), EncodeOpChunk(ops));
    ++out.op_chunks;
    ops.clear();
    bytes = 0;
  };
  for (const FrameOp& op : event.batch.ops) {
    const int64_t size = static_cast<int64_t>(EncodedOpSize(op));
    if (size + 256 > budget) {
      Discard(out, deadline);
      return absl::ResourceExhaustedError(
          absl::StrCat("the operation on frame '", OpName(op), "' alone needs ", size,
                       " bytes; the etcd store stages a batch in requests of at most ", budget,
                       " bytes (half of etcd's --max-request-bytes, ", options_.max_request_bytes,
                       "): give the frame fewer poses per operation"));
    }
    if (bytes + size > budget) flush_ops();
    ops.push_back(op);
    bytes += size;
    ++out.op_count;
  }
  flush_ops();

  std::vector<StagedRecord> slice;
  bytes = 0;
  const auto flush_records = [&] {
    if (slice.empty()) return;
    puts.emplace_back(ChunkKey(chunks, 'r', out.record_chunks), EncodeRecordChunk(slice));
    ++out.record_chunks;
    slice.clear();
    bytes = 0;
  };
  for (const StagedRecord& rec : records) {
    // A record is small (a newest sample), bounded by the frame's limits.
    const int64_t size = static_cast<int64_t>(rec.name.size() + rec.value.value_or("").size() + 32);
    if (bytes + size > budget) flush_records();
    slice.push_back(rec);
    bytes += size;
  }
  flush_records();
  // The chunks in parallel: etcd commits concurrent requests with one disk sync.
  if (absl::Status ps =
          ForEach(puts.size(), [&](size_t k) { return put(puts[k].first, puts[k].second, 0); });
      !ps.ok()) {
    return ps;
  }
  return out;
}

etcdserverpb::TxnRequest Staging::CommitTxn(const StagedBatch& staged,
                                            const std::string& guard_value, int64_t guard) const {
  etcdserverpb::TxnRequest txn = GuardedTxn(guard, guard_value);
  Require(&txn, keys_.staging + staged.id, etcdserverpb::Compare::GREATER, 0);
  etcdserverpb::PutRequest* marker = txn.add_success()->mutable_request_put();
  marker->set_key(keys_.committed + staged.id);
  marker->set_value(EncodeCommitMarker(CommitMarker{staged.id, staged.record_chunks}));
  etcdserverpb::RangeRequest* live = txn.add_failure()->mutable_request_range();
  live->set_key(keys_.staging + staged.id);
  live->set_keys_only(true);
  return txn;
}

etcdserverpb::TxnRequest Staging::BatchTxn(int64_t guard, const std::string& guard_value,
                                           const std::vector<StagedRecord>& records) const {
  etcdserverpb::TxnRequest txn = GuardedTxn(guard, guard_value);
  for (const StagedRecord& r : records) {
    if (!r.value) {
      txn.add_success()->mutable_request_delete_range()->set_key(keys_.frames + r.name);
    } else {
      etcdserverpb::PutRequest* put = txn.add_success()->mutable_request_put();
      put->set_key(keys_.frames + r.name);
      put->set_value(*r.value);
    }
  }
  return txn;
}

int64_t Staging::AfterFailedTxn(const etcdserverpb::TxnResponse& resp, int64_t guard,
                                absl::Time deadline) {
  if (resp.responses_size() > 1 && resp.responses(1).response_range().kvs_size() > 0) {
    const mvccpb::KeyValue& marker = resp.responses(1).response_range().kvs(0);
    Fold(marker.key().substr(keys_.committed.size()), marker.mod_revision(), deadline)
        .IgnoreError();  // retried by the next write or housekeeping
  }
  if (resp.responses_size() > 0 && resp.responses(0).response_range().kvs_size() > 0) {
    return resp.responses(0).response_range().kvs(0).mod_revision();
  }
  return guard + 1;
}

etcdserverpb::TxnRequest Staging::GuardedTxn(int64_t guard, const std::string& guard_value) const {
  etcdserverpb::TxnRequest txn;
  etcdserverpb::Compare* cmp = txn.add_compare();
  cmp->set_result(etcdserverpb::Compare::EQUAL);
  cmp->set_target(etcdserverpb::Compare::MOD);
  cmp->set_key(keys_.guard);
  cmp->set_mod_revision(guard);
  Require(&txn, keys_.committed, etcdserverpb::Compare::EQUAL, 0)
      ->set_range_end(PrefixEnd(keys_.committed));
  etcdserverpb::RangeRequest* read_guard = txn.add_failure()->mutable_request_range();
  read_guard->set_key(keys_.guard);
  read_guard->set_keys_only(true);
  etcdserverpb::RangeRequest* marker = txn.add_failure()->mutable_request_range();
  marker->set_key(keys_.committed);
  marker->set_range_end(PrefixEnd(keys_.committed));
  marker->set_limit(1);
  marker->set_keys_only(true);
  etcdserverpb::PutRequest* put = txn.add_success()->mutable_request_put();
  put->set_key(keys_.guard);
  put->set_value(guard_value);
  return txn;
}

void Staging::Discard(const StagedBatch& staged, absl::Time deadline) {
  etcdserverpb::TxnRequest txn;
  // Never the chunks of a batch that committed after all.
  Require(&txn, keys_.committed + staged.id, etcdserverpb::Compare::EQUAL, 0);
  etcdserverpb::DeleteRangeRequest* del = txn.add_success()->mutable_request_delete_range();
  del->set_key(keys_.Chunks(staged.id));
  del->set_range_end(PrefixEnd(keys_.Chunks(staged.id)));
  txn.add_success()->mutable_request_delete_range()->set_key(keys_.staging + staged.id);
  etcdserverpb::TxnResponse resp;
  Retry(deadline, [&](size_t i, grpc::ClientContext* ctx) {
    return endpoints_->kv[i]->Txn(ctx, txn, &resp);
  }).ok();
  etcdserverpb::LeaseRevokeRequest revoke;
  revoke.set_id(staged.lease);
  etcdserverpb::LeaseRevokeResponse revoked;
  Retry(std::min(deadline, absl::Now() + options_.txn_timeout), [&](size_t i,
                                                                    grpc::ClientContext* ctx) {
    return endpoints_->lease[i]->LeaseRevoke(ctx, revoke, &revoked);
  }).ok();
}

absl::Status Staging::ReadRecords(size_t i, const std::string& id, int64_t revision,
                                  std::vector<StagedRecord>* out, int64_t* chunks) {
  const std::string from = keys_.Chunks(id) + "r/";
  int64_t read_chunks = 0;
  // Chunks are up to chunk_bytes() each: two per page keeps a reply near --max-request-bytes.
  absl::StatusOr<int64_t> read =
      RangePaged(endpoints_->kv[i].get(), from, PrefixEnd(from), revision, 2, false,
                 options_.request_timeout, [&](const mvccpb::KeyValue& kv) {
                   ++read_chunks;
                   return DecodeRecordChunk(kv.value(), out);
                 });
  if (chunks != nullptr) *chunks = read_chunks;
  return read.status();
}

absl::Status Staging::ReadOps(size_t i, const GuardValue& g, int64_t revision,
                              std::vector<FrameOp>* out) {
  const std::string from = keys_.Chunks(g.batch_id) + "o/";
  int64_t chunks = 0;
  absl::StatusOr<int64_t> read =
      RangePaged(endpoints_->kv[i].get(), from, PrefixEnd(from), revision, 2, false,
                 options_.request_timeout, [&](const mvccpb::KeyValue& kv) {
                   ++chunks;
                   return DecodeOpChunk(kv.value(), out);
                 });
  if (!read.ok()) return read.status();
  if (chunks != g.op_chunks || static_cast<int64_t>(out->size()) != g.op_count) {
    return absl::DataLossError(absl::StrCat(
        "etcd store: staged batch ", g.batch_id, " has ", chunks, " op chunks and ", out->size(),
        " ops at revision ", revision, ", its guard names ", g.op_chunks, " and ", g.op_count));
  }
  return absl::OkStatus();
}

absl::Status Staging::Fold(const std::string& id, int64_t revision, absl::Time deadline) {
  std::vector<StagedRecord> records;
  if (absl::Status s = ReadRecords(endpoints_->Index(), id, 0, &records); !s.ok()) return s;
  const std::string marker = keys_.committed + id;
  std::atomic<bool> done{false};  // the marker is gone: folded by someone else
  const auto commit = [&](const etcdserverpb::TxnRequest& txn) -> absl::Status {
    etcdserverpb::TxnResponse resp;
    grpc::Status s = Retry(deadline, [&](size_t i, grpc::ClientContext* ctx) {
      return endpoints_->kv[i]->Txn(ctx, txn, &resp);
    });
    if (!s.ok()) return FromGrpc(s, absl::StrCat("fold of staged batch ", id));
    if (!resp.succeeded()) done = true;
    return absl::OkStatus();
  };
  std::vector<etcdserverpb::TxnRequest> txns(1);
  int64_t bytes = 0;
  for (const StagedRecord& rec : records) {
    if (txns.back().success_size() + 1 >= options_.max_txn_ops || bytes >= chunk_bytes()) {
      txns.emplace_back();
      bytes = 0;
    }
    etcdserverpb::TxnRequest& txn = txns.back();
    if (rec.value) {
      etcdserverpb::PutRequest* put = txn.add_success()->mutable_request_put();
      put->set_key(keys_.frames + rec.name);
      put->set_value(EncodeFoldedFrameValue(revision, *rec.value));
      bytes += static_cast<int64_t>(put->key().size() + put->value().size() + 32);
    } else {
      txn.add_success()->mutable_request_delete_range()->set_key(keys_.frames + rec.name);
    }
  }
  for (etcdserverpb::TxnRequest& txn : txns)
    Require(&txn, marker, etcdserverpb::Compare::GREATER, 0);
  // Distinct keys in each: in parallel (one disk sync for many).
  FRAMETREE_RETURN_IF_ERROR(ForEach(txns.size(), [&](size_t k) { return commit(txns[k]); }));
  if (done) return absl::OkStatus();
  etcdserverpb::TxnRequest last;
  Require(&last, marker, etcdserverpb::Compare::GREATER, 0);
  last.add_success()->mutable_request_delete_range()->set_key(marker);
  etcdserverpb::DeleteRangeRequest* chunks = last.add_success()->mutable_request_delete_range();
  chunks->set_key(keys_.Chunks(id));
  chunks->set_range_end(PrefixEnd(keys_.Chunks(id)));
  last.add_success()->mutable_request_delete_range()->set_key(keys_.staging + id);
  return commit(last);
}

absl::Status Staging::Housekeep(absl::Time deadline) {
  etcdserverpb::KV::Stub* kv = endpoints_->kv[endpoints_->Index()].get();
  std::vector<std::pair<std::string, int64_t>> markers;
  absl::StatusOr<int64_t> read =
      RangePaged(kv, keys_.committed, PrefixEnd(keys_.committed), 0, 100, true,
                 options_.request_timeout, [&](const mvccpb::KeyValue& k) {
                   markers.emplace_back(k.key().substr(keys_.committed.size()), k.mod_revision());
                   return absl::OkStatus();
                 });
  if (!read.ok()) return read.status();
  for (const auto& [id, revision] : markers) {
    if (absl::Status s = Fold(id, revision, deadline); !s.ok()) return s;
  }
  std::set<std::string> ids;
  read = RangePaged(kv, keys_.staged, PrefixEnd(keys_.staged), 0, 1000, true,
                    options_.request_timeout, [&](const mvccpb::KeyValue& k) {
                      const std::string rest = k.key().substr(keys_.staged.size());
                      ids.insert(rest.substr(0, rest.find('/')));
                      return absl::OkStatus();
                    });
  if (!read.ok()) return read.status();
  for (const std::string& id : ids) {
    etcdserverpb::TxnRequest txn;
    Require(&txn, keys_.committed + id, etcdserverpb::Compare::EQUAL, 0);
    Require(&txn, keys_.staging + id, etcdserverpb::Compare::EQUAL, 0);
    etcdserverpb::DeleteRangeRequest* del = txn.add_success()->mutable_request_delete_range();
    del->set_key(keys_.Chunks(id));
    del->set_range_end(PrefixEnd(keys_.Chunks(id)));
    etcdserverpb::TxnResponse resp;
    grpc::Status s = Retry(deadline, [&](size_t i, grpc::ClientContext* ctx) {
      return endpoints_->kv[i]->Txn(ctx, txn, &resp);
    });
    if (!s.ok()) return FromGrpc(s, "deleting an abandoned staged batch");
  }
  return absl::OkStatus();
}

}  // namespace frametree::store::etcd
