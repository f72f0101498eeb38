// Durability of committed revisions. A store knows core types only (no gRPC). Two kinds:
//   - a LocalStore (memory, SQLite): the server stages a batch on the frame tree, hands the
//     resulting revisions to Append(), and publishes them only once Append() returned OK, so
//     an acknowledged write is durable and a failed one leaves the tree equal to what is
//     stored;
//   - a ReplicatedStore (etcd, replicated_store.h): the store commits remotely, and its own
//     change stream feeds the tree.
// Store holds the one the server runs on, as --store chose it.
#ifndef FRAMETREE_STORE_STORE_H_
#define FRAMETREE_STORE_STORE_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "frametree/core/frame_tree.h"

namespace frametree::store {

class ReplicatedStore;

// What a store holds: the last committed revision and every frame as of that revision (for
// FrameTree::Restore).
struct PersistedState {
  int64_t revision = 0;
  TimeNs commit_time_ns = 0;
  std::vector<FrameRecord> frames;
  // Identifies the history these revisions belong to (GetStatsResponse.incarnation): kept by a
  // durable store across restarts, new for every memory store.
  std::string incarnation;
};

// A new random incarnation id: 16 hex digits.
std::string NewIncarnation();

class LocalStore {
 public:
  virtual ~LocalStore() = default;
  // The state to start from: revision 0 and no frames for a new store.
  virtual absl::StatusOr<PersistedState> Load() = 0;
  // Makes `revisions` (consecutive snapshots, oldest first, each with the event that made it)
  // durable, all or none. Errors: UNAVAILABLE (I/O error, read-only storage),
  // RESOURCE_EXHAUSTED (storage full); nothing of them is then stored.
  virtual absl::Status Append(absl::Span<const std::shared_ptr<const Snapshot>> revisions) = 0;
  // True when Append costs I/O (the server then batches writers: group commit).
  virtual bool durable() const = 0;
  // For logs: "memory", "sqlite:/path".
  virtual std::string Describe() const = 0;
  // Closes the store once nothing more is appended (the server calls it at shutdown, after its
  // last write; the SQLite store folds its log then). An error is the caller's to report; the
  // store's destructor closes it too, silently.
  virtual absl::Status Close() { return absl::OkStatus(); }
};

// Keeps nothing: the tree lives and dies with the process.
class MemoryStore final : public LocalStore {
 public:
  absl::StatusOr<PersistedState> Load() override {
    PersistedState state;
    state.incarnation = NewIncarnation();
    return state;
  }
  absl::Status Append(absl::Span<const std::shared_ptr<const Snapshot>>) override {
    return absl::OkStatus();
  }
  bool durable() const override { return false; }
  std::string Describe() const override { return "memory"; }
};

// The store the server runs on: exactly one of a local and a replicated store.
class Store final {
 public:
  explicit Store(std::unique_ptr<LocalStore> local);
  explicit Store(std::unique_ptr<ReplicatedStore> replicated);
  ~Store();

  LocalStore* local() const { return local_.get(); }
  ReplicatedStore* replicated() const { return replicated_.get(); }

  absl::StatusOr<PersistedState> Load();
  std::string Describe() const;
  // A local store's Close (a replicated store stops with the write path that started it).
  absl::Status Close();

 private:
  std::unique_ptr<LocalStore> local_;
  std::unique_ptr<ReplicatedStore> replicated_;
};

// "memory" -> MemoryStore; anything else is a SQLite file path (see sqlite_store.h). The etcd
// store ("etcd://...") lives in its own library: store::OpenAnyStore in etcd_store.h.
absl::StatusOr<std::unique_ptr<LocalStore>> OpenStore(const std::string& spec);

}  // namespace frametree::store

#endif  // FRAMETREE_STORE_STORE_H_
