// A replicated store (etcd, see etcd_store.h): a write commits remotely, and the tree is fed
// only by the store's own change stream, every replica's writes alike. The server builds the
// tree from Load(), then the write path hands it to Start() and submits every write here.
#ifndef FRAMETREE_STORE_REPLICATED_STORE_H_
#define FRAMETREE_STORE_REPLICATED_STORE_H_

#include <cstdint>
#include <functional>
#include <string>
#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "frametree/core/frame_tree.h"
#include "store/store.h"
#include "store/write_job.h"

namespace frametree::store {

class ReplicatedStore {
 public:
  virtual ~ReplicatedStore() = default;
  // The state to start from (a consistent read of everything stored).
  virtual absl::StatusOr<PersistedState> Load() = 0;
  // For logs: "etcd://host:port/prefix".
  virtual std::string Describe() const = 0;
  // Follows the change stream from where Load() left off, applying each revision to `tree`
  // (the tree Load()'s state was restored into); `on_applied` runs after each one.
  virtual absl::Status Start(FrameTree* tree, int max_frames, std::function<void()> on_applied) = 0;
  // Commits `batch` remotely; `done` gets its event once this replica's tree has applied it
  // (read-your-writes), or the error (nothing applied). Never blocks the caller. `check`, if
  // set, must pass on the revision the batch is staged on (again on every re-stage). `detail`
  // (may be null) gets the tree's refusal as WriteJob::detail says.
  void Submit(WriteBatch batch, WriteDone done, WriteCheck check, ErrorDetail* detail = nullptr) {
    Queue(WriteJob{false, 0, std::move(batch), std::move(done), std::move(check), detail});
  }
  // Deletes the frames whose time-to-live ran out (whichever replica gets there first).
  virtual void SubmitExpiry(TimeNs now_ns) = 0;
  // Blocks until everything submitted so far is answered.
  virtual void Flush() = 0;
  // Ends the change stream and the committer (answers what is queued with UNAVAILABLE).
  virtual void Stop() = 0;
  // True while the replica follows the stream and has applied everything committed before it
  // (re)connected; health is NOT_SERVING otherwise.
  virtual bool caught_up() const = 0;
  // How many times the replica reloaded its whole state (the stream it followed was gone).
  virtual int64_t reloads() const = 0;

 protected:
  // Submit's job, to commit.
  virtual void Queue(WriteJob job) = 0;
};

}  // namespace frametree::store

#endif  // FRAMETREE_STORE_REPLICATED_STORE_H_
