// The embedded default store: one SQLite file.
//
// What is kept (schema version 2, checked on open; the file's application_id marks it as a
// frametree store): one row per frame, and the last committed revision and its commit time
// (`meta`). A frame's row holds its name, parent, kind, time-to-live, history limits, authority,
// the revision that last changed it, its last arrival time, and its newest sample: a static
// frame's pose, a dynamic frame's newest (highest-stamped) sample. That is what a restarted
// server restores, so every acknowledged revision's frames and newest poses survive.
// Not kept: revisions before the last one (at_revision and WatchTree resume only from the
// last committed revision after a restart), and a dynamic frame's older samples (its history
// starts again from the newest sample after a restart). Keeping one row per frame makes a
// transaction touch one B-tree entry per changed frame (a batch's frames share pages when
// their names share a prefix), not one per sample plus pruning deletes: see BENCHMARKS.md.
//
// Schema version 1 (every sample of the history window, in a `samples` table) is migrated to
// version 2 on open, in one transaction (each frame keeps its newest sample); other versions
// are refused.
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

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "store/store.h"

struct sqlite3;
struct sqlite3_stmt;

namespace frametree::store {

class SqliteStore final : public Store {
 public:
  // Schema version stored in the file (PRAGMA user_version). Version 1 is migrated on open;
  // a file with another version is refused.
  static constexpr int kSchemaVersion = 2;
  // PRAGMA application_id of frametree stores ("FTre").
  static constexpr int kApplicationId = 0x46547265;

  // Opens or creates the store at `path`. Refuses (FAILED_PRECONDITION, with the reason and
  // the path) a file that is not a frametree store: not SQLite, empty or truncated, corrupt,
  // another application's database, or a schema version other than 1 or 2. Never modifies such a
  // file.
  static absl::StatusOr<std::unique_ptr<SqliteStore>> Open(const std::string& path);
  ~SqliteStore() override;

  absl::StatusOr<PersistedState> Load() override;
  absl::Status Append(absl::Span<const std::shared_ptr<const Snapshot>> revisions) override;
  bool durable() const override { return true; }
  std::string Describe() const override {
    return "sqlite:" + path_ + (read_only_ ? " (read-only storage: writes refused)" : "");
  }

 private:
  SqliteStore(std::string path, sqlite3* db);
  static absl::Status CreateNew(const std::string& path);
  absl::Status MigrateFromV1();
  void Close();
  absl::Status Prepare();
  absl::Status Exec(const char* sql);
  absl::Status Error(int rc, const char* what) const;

  std::string path_;
  sqlite3* db_;
  bool read_only_ = false;
  struct Statements;
  std::unique_ptr<Statements> stmts_;
};

}  // namespace frametree::store

#endif  // FRAMETREE_STORE_SQLITE_STORE_H_
