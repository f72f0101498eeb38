// Durability of committed revisions. A Store knows core types only (no gRPC): the server
// stages a batch on the frame tree, hands the resulting events to Append(), and publishes them
// only once Append() returned OK, so an acknowledged write is durable and a failed one leaves
// the tree equal to what is stored.
//
// A replicated backend (etcd, ReplicatedStore below) commits remotely instead, and its own
// change stream feeds the tree through FrameTree::Replay.
#ifndef FRAMETREE_STORE_STORE_H_
#define FRAMETREE_STORE_STORE_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "frametree/core/frame_tree.h"

namespace frametree::store {

// What a store holds: the last committed revision and every frame as of that revision (for
// FrameTree::Restore).
struct PersistedState {
  int64_t revision = 0;
  TimeNs commit_time_ns = 0;
  std::vector<FrameRecord> frames;
};

class Store {
 public:
  virtual ~Store() = default;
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
class MemoryStore final : public Store {
 public:
  absl::StatusOr<PersistedState> Load() override { return PersistedState{}; }
  absl::Status Append(absl::Span<const std::shared_ptr<const Snapshot>>) override {
    return absl::OkStatus();
  }
  bool durable() const override { return false; }
  std::string Describe() const override { return "memory"; }
};

// A replicated store (etcd, see etcd_store.h): a write commits remotely, and the tree is fed
// only by the store's own change stream, every replica's writes alike. The server builds the
// tree from Load(), then hands it to Start(); Append is not used.
class ReplicatedStore : public Store {
 public:
  using Done = std::function<void(absl::StatusOr<std::shared_ptr<const ChangeEvent>>)>;
  // Runs on the revision a batch is staged on, before it is sent; an error refuses the batch.
  // It may complete the batch from `base` (fields a request left to keep their stored value),
  // and must then be repeatable (it runs again, on the batch as given, at every re-stage).
  using Check = std::function<absl::Status(const Snapshot& base, WriteBatch& batch)>;
  absl::Status Append(absl::Span<const std::shared_ptr<const Snapshot>>) override {
    return absl::FailedPreconditionError("a replicated store commits through Submit");
  }
  bool durable() const override { return true; }
  // Follows the change stream from where Load() left off, applying each revision to `tree`
  // (the tree Load()'s state was restored into); `on_applied` runs after each one.
  virtual absl::Status Start(FrameTree* tree, int max_frames, std::function<void()> on_applied) = 0;
  // Commits `batch` remotely; `done` gets its event once this replica's tree has applied it
  // (read-your-writes), or the error (nothing applied). Never blocks the caller. `check`, if
  // set, must pass on the revision the batch is staged on (again on every re-stage).
  virtual void Submit(WriteBatch batch, Done done, Check check) = 0;
  // Deletes the frames whose time-to-live ran out (whichever replica gets there first).
  virtual void SubmitExpiry(TimeNs now_ns) = 0;
  // Blocks until everything submitted so far is answered.
  virtual void Flush() = 0;
  // Ends the change stream and the committer (answers what is queued with UNAVAILABLE).
  virtual void Stop() = 0;
  // True while the replica follows the stream and has applied everything committed before it
  // (re)connected; health is NOT_SERVING otherwise.
  virtual bool caught_up() const = 0;
};

// "memory" -> MemoryStore; anything else is a SQLite file path (see sqlite_store.h). The etcd
// store ("etcd://...") lives in its own library: store::OpenAnyStore in etcd_store.h.
absl::StatusOr<std::unique_ptr<Store>> OpenStore(const std::string& spec);

}  // namespace frametree::store

#endif  // FRAMETREE_STORE_STORE_H_
