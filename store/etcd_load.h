// A replica's load: a consistent read of the prefix at one revision, in pages that keep each
// reply far below etcd's and gRPC's message limits: the guard, then every frame key, with the
// records of a committed but not yet folded staged batch over them (etcd_staging.h).
#ifndef FRAMETREE_STORE_ETCD_LOAD_H_
#define FRAMETREE_STORE_ETCD_LOAD_H_

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "etcd/rpc.grpc.pb.h"
#include "store/etcd_staging.h"
#include "store/store.h"

namespace frametree::store::etcd {

struct Loaded {
  PersistedState state;
  int64_t header_revision = 0;  // the revision read
  int64_t guard_revision = 0;   // the guard's mod_revision (a fence's is not a tree revision)
};

// Staging::ReadRecords on the endpoint the load reads from (the records, and how many chunks
// held them).
using ReadRecords = std::function<absl::Status(const std::string& id, int64_t revision,
                                               std::vector<StagedRecord>*, int64_t* chunks)>;

// The frames come in name order, each with its modified revision.
absl::StatusOr<Loaded> LoadPrefix(etcdserverpb::KV::Stub* kv, const Keys& keys,
                                  const EtcdOptions& options, const ReadRecords& read_records);

}  // namespace frametree::store::etcd

#endif  // FRAMETREE_STORE_ETCD_LOAD_H_
