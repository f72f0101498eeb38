// Checkpoints a SQLite database in WAL mode from a connection and a thread of its own, so that
// the writer's commits do not copy the WAL into the database file themselves. (SQLite's own
// auto-checkpoint runs inside the commit that takes the WAL past 1,000 pages: it copies about
// 4 MB and syncs the database file, several milliseconds on that one write.) The writer's
// connection reports its WAL's size after each commit (Attach); past `pages` the checkpointer
// wakes and runs a PASSIVE checkpoint, which never blocks the writer. Should the checkpointer
// fall far behind (8 times `pages`), the writer checkpoints inline, as SQLite would, so the WAL
// stays bounded whatever happens.
#ifndef FRAMETREE_STORE_SQLITE_CHECKPOINTER_H_
#define FRAMETREE_STORE_SQLITE_CHECKPOINTER_H_

#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"

struct sqlite3;

namespace frametree::store {

class SqliteCheckpointer {
 public:
  // Opens a second connection to the database at `path` and starts the thread; from then on
  // `writer` (the store's connection, in WAL mode) has its auto-checkpoint replaced.
  static absl::StatusOr<std::unique_ptr<SqliteCheckpointer>> Attach(const std::string& path,
                                                                    sqlite3* writer, int pages);
  // Restores the writer's auto-checkpoint, stops the thread and closes its connection.
  ~SqliteCheckpointer();

  // Checkpoints so far that copied pages into the database (for tests).
  int checkpoints() const;

 private:
  SqliteCheckpointer(sqlite3* writer, sqlite3* own, int pages);
  static int OnCommit(void* self, sqlite3* db, const char* name, int pages);
  void Run();

  sqlite3* const writer_;
  sqlite3* const own_;
  const int pages_;
  mutable absl::Mutex mu_;
  bool wanted_ ABSL_GUARDED_BY(mu_) = false;
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  int checkpoints_ ABSL_GUARDED_BY(mu_) = 0;
  std::thread thread_;
};

}  // namespace frametree::store

#endif  // FRAMETREE_STORE_SQLITE_CHECKPOINTER_H_
