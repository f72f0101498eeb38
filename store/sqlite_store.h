// The embedded default store: one SQLite file.
//
// What is kept (schema version 3, checked on open; the file's application_id marks it as a
// frametree store): every frame with its newest sample, and the last committed revision and its
// commit time. A frame's state is its name, parent, kind, time-to-live, history limits,
// authority, the revision that last changed it, its last arrival time, and its newest sample: a
// static frame's pose, a dynamic frame's newest (highest-stamped) sample. That is what a
// restarted server restores, so every acknowledged revision's frames and newest poses survive.
// Not kept: revisions before the last one (at_revision and WatchTree resume only from the
// last committed revision after a restart), and a dynamic frame's older samples (its history
// starts again from the newest sample after a restart).
//
// Layout: `frames` (one row per frame) and `meta` (revision, commit time) hold the state as of
// the fold revision F; the `log` table holds one row per Append after F (a write-behind log):
// the group's last revision, its commit time, and a blob with the after-image of every frame
// the group touched (a tombstone for a deleted or expired one; see sqlite_log_images.h for
// the encoding). An Append writes one log row, not one `frames` row per touched frame: that is most
// of what a durable write costs in SQLite. Every `fold_every_groups` groups, or when a
// group would take the log beyond `fold_max_log_bytes`, a fold starts: the groups' own
// transactions write the frames touched since the last fold into `frames` (from each group's
// snapshot, the newest state), a bounded step per group (`fold_step_frames` and twice the
// group's own frames), and the group that can write every frame still pending deletes the log
// rows and moves `meta` to its revision: no extra fsync, and no write pays for a bulk load
// before it. Load()
// reads `frames`, then replays the log rows in revision order; a malformed log row (its CRC-32 does
// not match) is DATA_LOSS. A close folds too, if this connection appended since the last fold (a
// store only opened and loaded leaves its log to be replayed again); recovery does not depend on
// it.
//
// Schema version 2 (no log) gets the empty `log` table on open, and version 1 (every sample of
// the history window, in a `samples` table) is migrated to version 3, each frame keeping its
// newest sample; both in one transaction. Other versions are refused.
//
// On read-only storage the file is opened read-only: the tree is served, writes fail with
// UNAVAILABLE. Storage that fills up fails writes with RESOURCE_EXHAUSTED (nothing of them is
// kept, in memory or on disk) until space returns.
//
// Durability: WAL journal with synchronous=FULL: a transaction is on disk (fsync of the WAL)
// before Append returns, so an acknowledged revision survives a crash or power loss. Several
// revisions given to one Append share one transaction (group commit).
#ifndef FRAMETREE_STORE_SQLITE_STORE_H_
#define FRAMETREE_STORE_SQLITE_STORE_H_

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/container/btree_set.h"
#include "absl/status/statusor.h"
#include "store/sqlite_checkpointer.h"
#include "store/store.h"

struct sqlite3;
struct sqlite3_stmt;

namespace frametree::store {

struct SqliteStoreOptions {
  // A group's transaction folds the log into `frames` when it is the fold_every_groups-th
  // group since the last fold (1: every group writes `frames` directly, no log rows), or when
  // the group's images would take the log beyond fold_max_log_bytes (a group larger than that
  // folds directly). 64 groups amortise the fold's one upsert per touched frame over 64
  // transactions (a publisher re-sending the same frames touches each of them once per fold,
  // not once per group), while a restart replays at most 63 log rows; 8 MiB bounds the log
  // (and the replay) when groups are large or touch many different frames.
  int fold_every_groups = 64;
  size_t fold_max_log_bytes = size_t{8} << 20;
  // A fold that more frames are pending for than a group may write proceeds in steps: each
  // group writes up to fold_step_frames + twice its own frames (key order), so a one-frame
  // write after a bulk load does a bounded step, not the whole load's frames; the group that
  // can write all that is left completes the fold.
  size_t fold_step_frames = 256;
  // The WAL is copied into the database file (a checkpoint) by a thread and connection of the
  // store's own once it holds this many pages (sqlite_checkpointer.h), not inside the commit
  // that takes it there; 0: SQLite's auto-checkpoint inside that commit.
  int background_checkpoint_pages = 1000;
  // Fold on close (if this connection appended), so that the next start replays nothing.
  // Tests turn it off to close like a crash between groups.
  bool fold_on_close = true;
};

class SqliteStore final : public LocalStore {
 public:
  // Schema version stored in the file (PRAGMA user_version). Versions 1 and 2 are migrated on
  // open; a file with another version is refused.
  static constexpr int kSchemaVersion = 3;
  // PRAGMA application_id of frametree stores ("FTre").
  static constexpr int kApplicationId = 0x46547265;

  // Opens or creates the store at `path`. Refuses (FAILED_PRECONDITION, with the reason and
  // the path) a file that is not a frametree store: not SQLite, empty or truncated, corrupt,
  // another application's database, or a schema version other than 1, 2 or 3. Never modifies
  // such a file.
  static absl::StatusOr<std::unique_ptr<SqliteStore>> Open(const std::string& path,
                                                           SqliteStoreOptions options = {});
  // Closes the file (the destructor does it too, ignoring the status). With fold_on_close,
  // and if this connection appended since the last fold, first folds the log; a failed fold
  // is rolled back (the log stays and replays on the next start) and returned, UNAVAILABLE
  // or RESOURCE_EXHAUSTED, for the caller to report. Load and Append fail afterwards.
  absl::Status Close() override;
  ~SqliteStore() override;

  absl::StatusOr<PersistedState> Load() override;
  absl::Status Append(absl::Span<const std::shared_ptr<const Snapshot>> revisions) override;
  bool durable() const override { return true; }
  // Checkpoints the store's own thread has run (background_checkpoint_pages), for tests.
  int background_checkpoints() const { return checkpointer_ ? checkpointer_->checkpoints() : 0; }
  std::string Describe() const override {
    return "sqlite:" + path_ + (read_only_ ? " (read-only storage: writes refused)" : "");
  }

 private:
  // The file's incarnation (PersistedState::incarnation), made on its first load.
  std::string Incarnation();
  SqliteStore(std::string path, sqlite3* db);
  static absl::Status CreateNew(const std::string& path);
  absl::Status Migrate(int64_t from_version);
  // Reads and checks one row of `frames` (the statement's current row, all columns in table
  // order); DATA_LOSS naming the frame, the column and the reason if it is not one this store
  // could have written.
  absl::StatusOr<FrameRecord> ReadFrameRow(sqlite3_stmt* q) const;
  // Reads and checks the log's rows in revision order (all after `fold_revision`), notes them
  // for the next fold, and if `frames` is not null replays them onto it (the state as of the
  // fold, in name order; still in name order after), setting `revision` and `commit_time_ns`
  // to the last row's.
  absl::Status ReadLog(int64_t fold_revision, std::vector<FrameRecord>* frames, int64_t* revision,
                       TimeNs* commit_time_ns);
  // Inside a transaction: writes each of `names` into `frames` as it stands in `after` (a
  // frame `after` lacks: its row is deleted).
  absl::Status WriteFrames(const Snapshot& after, absl::Span<const absl::string_view> names);
  // Inside a transaction: writes every pending frame, and `also`, into `frames` as they stand
  // in `after`, deletes the log rows and sets `meta` to `after`.
  absl::Status Fold(const Snapshot& after, absl::Span<const absl::string_view> also);
  absl::Status Prepare();
  absl::Status Exec(const char* sql);
  absl::Status Error(int rc, const char* what) const;

  std::string path_;
  sqlite3* db_;
  bool read_only_ = false;
  SqliteStoreOptions options_;
  // The log since the last fold: its rows, the bytes of their images, and the frames they
  // touched whose `frames` row a fold has not yet written since, in key order (known once Load
  // or the first Append read the log; after a restart every frame the log touched).
  bool log_known_ = false;
  int log_groups_ = 0;
  size_t log_bytes_ = 0;
  absl::btree_set<std::string> pending_;
  // The newest state made durable by this connection (for the fold on close).
  std::shared_ptr<const Snapshot> last_appended_;
  struct Statements;
  std::unique_ptr<Statements> stmts_;
  std::unique_ptr<SqliteCheckpointer> checkpointer_;  // null: read-only, or turned off
};

}  // namespace frametree::store

#endif  // FRAMETREE_STORE_SQLITE_STORE_H_
