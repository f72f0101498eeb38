// Batches too big for one etcd transaction (more than --max-txn-ops changed frames, or more than
// --max-request-bytes), committed atomically all the same: staged under their own keys, made
// visible by one small guarded Txn, then folded into the frame keys.
//
// Keys under PREFIX (besides guard and f/, etcd_store.h), ID a batch id (replica, write, try):
//   PREFIX/st/ID           put first, on a lease of EtcdOptions::stage_ttl: the batch is being
//                          staged by a live replica
//   PREFIX/s/ID/o/NNNNNN   the batch's ops, in order, in chunks that each fit one request
//   PREFIX/s/ID/r/NNNNNN   every changed frame's record after the batch (or its deletion)
//   PREFIX/c/ID            the commit marker, from the commit until the records are folded
// Readers ignore s/ and st/: a staged batch is invisible until its commit.
//
// 1. Stage: grant a lease, put st/ID on it, put the chunks (each Put within the limits).
// 2. Commit, one Txn: guard's mod_revision == the revision staged on (as for a small batch),
//    no key under c/ (the last staged batch is folded), st/ID present (its lease is alive);
//    then put the guard (a pointer value naming ID, the op chunk and op counts) and c/ID. Its
//    revision R is the batch's frametree revision. Followers see the guard move, read the op
//    chunks at R (revision-pinned, so later deletions do not matter) and replay the batch.
// 3. Fold: copy the record chunks into f/NAME (each value keeping R as its modified revision),
//    in Txns within the limits that each require c/ID, then delete c/ID, s/ID/ and st/ID in one.
//    No batch commits while c/ID exists (step 2's compare), so the fold cannot overwrite a later
//    write; every replica may fold (a write blocked by c/ID does, so does housekeeping), and
//    folding twice writes the same values. A loader that finds c/ID reads its record chunks
//    over the frame keys (at one revision).
// Garbage: chunks of a batch with neither c/ID nor st/ID (its stager died, or gave up) are
// deleted by one Txn that requires both absent; a stager whose lease ran out fails step 2 and
// stages again. Housekeeping (fold what is committed, delete such garbage) runs when a replica
// starts, every stage_ttl, and before each staged batch.
#ifndef FRAMETREE_STORE_ETCD_STAGING_H_
#define FRAMETREE_STORE_ETCD_STAGING_H_

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "etcd/rpc.grpc.pb.h"
#include "store/etcd_store.h"
#include "store/etcd_values.h"

namespace frametree::store::etcd {

struct Keys {
  explicit Keys(const std::string& prefix);
  std::string guard;      // PREFIX/guard
  std::string frames;     // PREFIX/f/
  std::string staged;     // PREFIX/s/
  std::string staging;    // PREFIX/st/
  std::string committed;  // PREFIX/c/
  std::string Chunks(const std::string& id) const { return staged + id + "/"; }
};

// The endpoints' stubs and which one is in use (shared by the store's threads).
struct Endpoints {
  std::vector<std::string> names;
  std::vector<std::unique_ptr<etcdserverpb::KV::Stub>> kv;
  std::vector<std::unique_ptr<etcdserverpb::Lease::Stub>> lease;
  std::atomic<size_t> current{0};
  size_t Index() const { return current.load() % kv.size(); }
  void Rotate() { current.fetch_add(1); }
};

// Reads [key, end) at `revision` (0: the current one) in pages of at most `limit` keys, all at
// the revision of the first page; calls `fn` for each key in order. Returns that revision.
absl::StatusOr<int64_t> RangePaged(etcdserverpb::KV::Stub* kv, const std::string& key,
                                   const std::string& end, int64_t revision, int64_t limit,
                                   bool keys_only, absl::Duration timeout,
                                   const std::function<absl::Status(const mvccpb::KeyValue&)>& fn);

struct StagedBatch {
  std::string id;
  int64_t lease = 0;
  int64_t op_chunks = 0;
  int64_t op_count = 0;
  int64_t record_chunks = 0;
};

class Staging {
 public:
  Staging(const EtcdOptions& options, const Keys& keys, Endpoints* endpoints)
      : options_(options), keys_(keys), endpoints_(endpoints) {}

  // The bytes of one chunk (and of one fold Txn's values): well within --max-request-bytes.
  int64_t chunk_bytes() const { return options_.max_request_bytes / 2; }

  // Step 1. RESOURCE_EXHAUSTED if one op alone is larger than a chunk (naming its frame).
  absl::StatusOr<StagedBatch> Stage(const std::string& id, const ChangeEvent& event,
                                    const std::vector<StagedRecord>& records, absl::Time deadline);
  // Step 2's Txn on guard revision `guard`; its failure branch reads the guard (response 0),
  // the first commit marker (1) and st/ID (2).
  etcdserverpb::TxnRequest CommitTxn(const StagedBatch& staged, const std::string& guard_value,
                                     int64_t guard) const;
  // Deletes what a batch that did not commit staged (best effort: garbage otherwise).
  void Discard(const StagedBatch& staged, absl::Time deadline);
  // Step 3 for the batch committed at `revision`; OK if another replica folded it first.
  absl::Status Fold(const std::string& id, int64_t revision, absl::Time deadline);
  // Folds every committed batch and deletes garbage.
  absl::Status Housekeep(absl::Time deadline);

  // Makes every call give up at once (the store is stopping).
  void Cancel() { cancelled_ = true; }

  // The ops of a staged batch (its guard value `g`), read at `revision` through endpoint `i`.
  absl::Status ReadOps(size_t i, const GuardValue& g, int64_t revision, std::vector<FrameOp>* out);
  // The record chunks of batch `id`, read at `revision` through endpoint `i`; `chunks` (if
  // not null) gets how many there were.
  absl::Status ReadRecords(size_t i, const std::string& id, int64_t revision,
                           std::vector<StagedRecord>* out, int64_t* chunks = nullptr);

  // A batch's one Txn (when it fits): the guard compare, no commit marker, the guard's new
  // value and every changed frame's key.
  etcdserverpb::TxnRequest BatchTxn(int64_t guard, const std::string& guard_value,
                                    const std::vector<StagedRecord>& records) const;
  // What every commit Txn starts with: the guard at revision `guard` and no commit marker
  // (compares), the guard's new value (the first success op); the failure branch reads the
  // guard (response 0) and the first marker (1).
  etcdserverpb::TxnRequest GuardedTxn(int64_t guard, const std::string& guard_value) const;
  // After a failed commit Txn: folds the batch whose marker blocked it, if any; returns the guard
  // revision the Txn found (or `guard` + 1).
  int64_t AfterFailedTxn(const etcdserverpb::TxnResponse& resp, int64_t guard, absl::Time deadline);

 private:
  // Calls `call` on the current endpoint, rotating and retrying after transient errors until
  // `deadline` (for idempotent calls only).
  grpc::Status Retry(absl::Time deadline,
                     const std::function<grpc::Status(size_t, grpc::ClientContext*)>& call);

  const EtcdOptions& options_;
  const Keys& keys_;
  Endpoints* const endpoints_;
  std::atomic<bool> cancelled_{false};
};

}  // namespace frametree::store::etcd

#endif  // FRAMETREE_STORE_ETCD_STAGING_H_
