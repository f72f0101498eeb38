// The replicated store: several frametree-server replicas share one tree through an etcd v3
// cluster (etcd 3.4's gRPC API, proto/etcd/). `--store=etcd://HOST:PORT[,HOST:PORT...]/PREFIX`.
//
// Keys under PREFIX:
//   PREFIX/guard      the last revision's batch, as applied (its ops with every stamp, commit
//                     time, authority, the writing replica's write id); its mod_revision is
//                     the frametree revision. Every write is one Txn that compares this key's
//                     mod_revision with the revision the replica staged the batch on, so
//                     batches through different replicas never interleave and
//                     expected_revision keeps its meaning.
//   PREFIX/f/NAME     one frame's record (parent, kind, limits, TTL, authority, last arrival)
//                     and its newest sample, for a replica that starts or reloads.
//   PREFIX/st/, s/, c/ a batch too big for one Txn, staged and committed (etcd_staging.h).
// The values' encodings: etcd_values.h.
// Revisions are etcd's: increasing, not consecutive (other keys, fences and compactions take
// numbers too).
//
// A replica loads a consistent Range of the prefix at one revision, then watches the guard key
// from the next one (with etcd's "hasleader" metadata, so a member cut off from its leader ends
// the watch), replaying each batch at its etcd revision. A watch overtaken by compaction
// reloads (FrameTree::Reset). A write is staged locally (validation, stamps), sent as one Txn,
// and answered once the change stream has applied it here. A write whose Txn timed out or lost
// its connection is resolved against the guard key: a fence Txn (the guard compare of the
// write, writing a fence marker) either succeeds, proving the write never committed, or fails
// because the guard moved, and the follower then tells whether that was this write (by write
// id). A write is never applied twice.
//
// Limits (etcd 3.4 defaults): at most 128 operations per Txn (one per changed frame + the
// guard) and 1.5 MiB per request. A batch beyond them is staged under its own keys and made
// visible by one guarded Txn (etcd_staging.h): as atomic, and guarded alike. A load reads in
// pages of keys at one revision. What a reloading replica gets: each dynamic frame's newest
// sample only (the older history lives in the replicas that applied the revisions).
#ifndef FRAMETREE_STORE_ETCD_STORE_H_
#define FRAMETREE_STORE_ETCD_STORE_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "store/replicated_store.h"
#include "store/store.h"

namespace frametree::store {

struct EtcdOptions {
  std::vector<std::string> endpoints;  // host:port
  std::string prefix = "/frametree";
  // Per etcd read (Range, Status).
  absl::Duration request_timeout = absl::Seconds(3);
  // Per write Txn (and fence); a write whose Txn exceeds it is resolved (see above).
  absl::Duration txn_timeout = absl::Seconds(3);
  // How long a write may take in all (retries after a lost guard compare, resolution).
  absl::Duration write_timeout = absl::Seconds(20);
  int max_txn_ops = 128;                // etcd's --max-txn-ops
  int64_t max_request_bytes = 1572864;  // etcd's --max-request-bytes (1.5 MiB)
  // The lease of a batch being staged (etcd_staging.h): it must commit within it, and the
  // chunks of a replica that died while staging are deleted once it ran out (housekeeping
  // also runs this often).
  absl::Duration stage_ttl = absl::Seconds(30);
  // Frame keys per Range of a load (~250 bytes a key: ~12 MB a page; the store's channel takes
  // up to 512 MiB, etcd sends any size). Large, because etcd 3.4 counts every key from a page's
  // start to the prefix's end to answer it: pages of P keys cost N^2 / 2P key visits in all
  // (at 1e6 frames, 1e7 with 50,000 a page; 1e8, some 10 s, with 5,000).
  int64_t load_page_keys = 50000;
};

// "etcd://h:p,h:p/prefix" -> options; INVALID_ARGUMENT naming what is wrong.
absl::StatusOr<EtcdOptions> ParseEtcdSpec(const std::string& spec);

// Connects to etcd; UNAVAILABLE if no endpoint answers within the request timeout.
absl::StatusOr<std::unique_ptr<ReplicatedStore>> OpenEtcdStore(const EtcdOptions& options);

// OpenStore, plus "etcd://..." specs.
absl::StatusOr<std::unique_ptr<Store>> OpenAnyStore(const std::string& spec);

}  // namespace frametree::store

#endif  // FRAMETREE_STORE_ETCD_STORE_H_
