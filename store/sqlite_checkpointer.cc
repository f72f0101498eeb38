#include "store/sqlite_checkpointer.h"

#include <sqlite3.h>

#include <utility>

#include "absl/strings/str_cat.h"

namespace frametree::store {

absl::StatusOr<std::unique_ptr<SqliteCheckpointer>> SqliteCheckpointer::Attach(
    const std::string& path, sqlite3* writer, int pages) {
  sqlite3* own = nullptr;
  if (int rc =
          sqlite3_open_v2(path.c_str(), &own, SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX, nullptr);
      rc != SQLITE_OK) {
    std::string message = own != nullptr ? sqlite3_errmsg(own) : sqlite3_errstr(rc);
    sqlite3_close(own);
    return absl::UnavailableError(
        absl::StrCat("cannot open store '", path, "' for checkpoints: ", message));
  }
  // A connection checkpoints only once it has opened the WAL, which its first read does; it
  // syncs what it copies as the writer does.
  if (int rc = sqlite3_exec(own, "PRAGMA synchronous = FULL; SELECT count(*) FROM sqlite_schema",
                            nullptr, nullptr, nullptr);
      rc != SQLITE_OK) {
    std::string message = sqlite3_errmsg(own);
    sqlite3_close(own);
    return absl::UnavailableError(
        absl::StrCat("cannot read store '", path, "' for checkpoints: ", message));
  }
  return std::unique_ptr<SqliteCheckpointer>(new SqliteCheckpointer(writer, own, pages));
}

SqliteCheckpointer::SqliteCheckpointer(sqlite3* writer, sqlite3* own, int pages)
    : writer_(writer), own_(own), pages_(pages) {
  thread_ = std::thread([this] { Run(); });
  // (Setting a WAL hook turns SQLite's auto-checkpoint off for that connection.)
  sqlite3_wal_hook(writer_, &SqliteCheckpointer::OnCommit, this);
}

SqliteCheckpointer::~SqliteCheckpointer() {
  sqlite3_wal_autocheckpoint(writer_, 1000);  // SQLite's default, and its hook back
  {
    absl::MutexLock lock(&mu_);
    stop_ = true;
  }
  thread_.join();
  sqlite3_close(own_);
}

int SqliteCheckpointer::checkpoints() const {
  absl::MutexLock lock(&mu_);
  return checkpoints_;
}

// On the writer's thread, after each commit, with the WAL's size in pages.
int SqliteCheckpointer::OnCommit(void* self, sqlite3* db, const char* name, int pages) {
  auto* c = static_cast<SqliteCheckpointer*>(self);
  if (pages >= 8 * c->pages_) {
    sqlite3_wal_checkpoint_v2(db, name, SQLITE_CHECKPOINT_PASSIVE, nullptr, nullptr);
  } else if (pages >= c->pages_) {
    absl::MutexLock lock(&c->mu_);
    c->wanted_ = true;
  }
  return SQLITE_OK;
}

void SqliteCheckpointer::Run() {
  for (;;) {
    {
      absl::MutexLock lock(&mu_);
      mu_.Await(absl::Condition(
          +[](SqliteCheckpointer* c)
               ABSL_EXCLUSIVE_LOCKS_REQUIRED(c->mu_) { return c->wanted_ || c->stop_; },
          this));
      if (stop_) return;
      wanted_ = false;
    }
    // PASSIVE: copies what no reader still needs, without waiting for the writer. A failure
    // (SQLITE_BUSY with another checkpoint) leaves the WAL for the next wake-up.
    int log = 0, copied = 0;
    const int rc =
        sqlite3_wal_checkpoint_v2(own_, nullptr, SQLITE_CHECKPOINT_PASSIVE, &log, &copied);
    absl::MutexLock lock(&mu_);
    if (rc == SQLITE_OK && copied > 0) ++checkpoints_;
  }
}

}  // namespace frametree::store
