#include "store/etcd_staging.h"

#include <algorithm>
#include <set>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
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
  grpc::Status s(grpc::StatusCode::DEADLINE_EXCEEDED, "no attempt before the write deadline");
  while (absl::Now() < deadline) {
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

  std::vector<FrameOp> ops;
  int64_t bytes = 0;
  const auto flush_ops = [&]() -> absl::Status {
    if (ops.empty()) return absl::OkStatus();
    absl::Status ps = put(ChunkKey(chunks, 'o', out.op_chunks), EncodeOpChunk(ops), 0);
    ++out.op_chunks;
    ops.clear();
    bytes = 0;
    return ps;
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
    if (bytes + size > budget) {
      if (absl::Status ps = flush_ops(); !ps.ok()) return ps;
    }
    ops.push_back(op);
    bytes += size;
    ++out.op_count;
  }
  if (absl::Status ps = flush_ops(); !ps.ok()) return ps;

  std::vector<StagedRecord> slice;
  bytes = 0;
  const auto flush_records = [&]() -> absl::Status {
    if (slice.empty()) return absl::OkStatus();
    absl::Status ps = put(ChunkKey(chunks, 'r', out.record_chunks), EncodeRecordChunk(slice), 0);
    ++out.record_chunks;
    slice.clear();
    bytes = 0;
    return ps;
  };
  for (const StagedRecord& rec : records) {
    // Records are small (a newest sample each); a fold Txn holds at most max_txn_ops - 1.
    const int64_t size = static_cast<int64_t>(rec.name.size() + rec.value.value_or("").size() + 64);
    if (bytes + size > budget || static_cast<int>(slice.size()) + 1 >= options_.max_txn_ops) {
      if (absl::Status ps = flush_records(); !ps.ok()) return ps;
    }
    slice.push_back(rec);
    bytes += size;
  }
  if (absl::Status ps = flush_records(); !ps.ok()) return ps;
  return out;
}

etcdserverpb::TxnRequest Staging::CommitTxn(const StagedBatch& staged,
                                            const std::string& guard_value, int64_t guard) const {
  etcdserverpb::TxnRequest txn;
  etcdserverpb::Compare* cmp = txn.add_compare();
  cmp->set_result(etcdserverpb::Compare::EQUAL);
  cmp->set_target(etcdserverpb::Compare::MOD);
  cmp->set_key(keys_.guard);
  cmp->set_mod_revision(guard);
  RequireNoMarker(&txn);
  Require(&txn, keys_.staging + staged.id, etcdserverpb::Compare::GREATER, 0);
  etcdserverpb::PutRequest* guard_put = txn.add_success()->mutable_request_put();
  guard_put->set_key(keys_.guard);
  guard_put->set_value(guard_value);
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
  etcdserverpb::TxnRequest txn;
  etcdserverpb::Compare* cmp = txn.add_compare();
  cmp->set_result(etcdserverpb::Compare::EQUAL);
  cmp->set_target(etcdserverpb::Compare::MOD);
  cmp->set_key(keys_.guard);
  cmp->set_mod_revision(guard);
  RequireNoMarker(&txn);
  etcdserverpb::PutRequest* guard_put = txn.add_success()->mutable_request_put();
  guard_put->set_key(keys_.guard);
  guard_put->set_value(guard_value);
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

void Staging::RequireNoMarker(etcdserverpb::TxnRequest* txn) const {
  Require(txn, keys_.committed, etcdserverpb::Compare::EQUAL, 0)
      ->set_range_end(PrefixEnd(keys_.committed));
  etcdserverpb::RangeRequest* guard = txn->add_failure()->mutable_request_range();
  guard->set_key(keys_.guard);
  guard->set_keys_only(true);
  etcdserverpb::RangeRequest* marker = txn->add_failure()->mutable_request_range();
  marker->set_key(keys_.committed);
  marker->set_range_end(PrefixEnd(keys_.committed));
  marker->set_limit(1);
  marker->set_keys_only(true);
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
                                  std::vector<StagedRecord>* out) {
  const std::string from = keys_.Chunks(id) + "r/";
  // Chunks are up to chunk_bytes() each: two per page keeps a reply near --max-request-bytes.
  absl::StatusOr<int64_t> read = RangePaged(
      endpoints_->kv[i].get(), from, PrefixEnd(from), revision, 2, false, options_.request_timeout,
      [&](const mvccpb::KeyValue& kv) { return DecodeRecordChunk(kv.value(), out); });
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
  const auto commit = [&](etcdserverpb::TxnRequest& txn, bool* done) -> absl::Status {
    etcdserverpb::TxnResponse resp;
    grpc::Status s = Retry(deadline, [&](size_t i, grpc::ClientContext* ctx) {
      return endpoints_->kv[i]->Txn(ctx, txn, &resp);
    });
    if (!s.ok()) return FromGrpc(s, absl::StrCat("fold of staged batch ", id));
    *done = !resp.succeeded();  // the marker is gone: folded by someone else
    return absl::OkStatus();
  };
  etcdserverpb::TxnRequest txn;
  int64_t bytes = 0;
  bool done = false;
  for (size_t k = 0; k <= records.size() && !done; ++k) {
    const bool last = k == records.size();
    if (!last) {
      const StagedRecord& rec = records[k];
      std::string value = rec.value ? EncodeFoldedFrameValue(revision, *rec.value) : std::string();
      bytes += static_cast<int64_t>(rec.name.size() + value.size() + 64);
      if (rec.value) {
        etcdserverpb::PutRequest* put = txn.add_success()->mutable_request_put();
        put->set_key(keys_.frames + rec.name);
        put->set_value(std::move(value));
      } else {
        txn.add_success()->mutable_request_delete_range()->set_key(keys_.frames + rec.name);
      }
    }
    const bool full = txn.success_size() + 1 >= options_.max_txn_ops || bytes >= chunk_bytes();
    if ((last || full) && txn.success_size() > 0) {
      Require(&txn, marker, etcdserverpb::Compare::GREATER, 0);
      if (absl::Status s = commit(txn, &done); !s.ok()) return s;
      txn.Clear();
      bytes = 0;
    }
  }
  if (done) return absl::OkStatus();
  Require(&txn, marker, etcdserverpb::Compare::GREATER, 0);
  txn.add_success()->mutable_request_delete_range()->set_key(marker);
  etcdserverpb::DeleteRangeRequest* chunks = txn.add_success()->mutable_request_delete_range();
  chunks->set_key(keys_.Chunks(id));
  chunks->set_range_end(PrefixEnd(keys_.Chunks(id)));
  txn.add_success()->mutable_request_delete_range()->set_key(keys_.staging + id);
  return commit(txn, &done);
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
