// Opening the SQLite store: what a file must be to be opened, creating a new store, and
// migrating schema versions 1 and 2 to 3.
#include <sqlite3.h>
#include <sys/stat.h>
#include <sys/statvfs.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <vector>

#include "absl/strings/str_cat.h"
#include "frametree/core/status_macros.h"
#include "store/sqlite_statement.h"
#include "store/sqlite_store.h"

namespace frametree::store {
namespace sqlite {

absl::StatusOr<int64_t> QueryInt(sqlite3* db, const char* sql) {
  sqlite3_stmt* stmt = nullptr;
  int rc = sqlite3_prepare_v2(db, sql, -1, &stmt, nullptr);
  if (rc != SQLITE_OK) return absl::UnavailableError(sqlite3_errmsg(db));
  rc = sqlite3_step(stmt);
  int64_t value = rc == SQLITE_ROW ? sqlite3_column_int64(stmt, 0) : 0;
  std::string error = rc == SQLITE_ROW || rc == SQLITE_DONE ? "" : sqlite3_errmsg(db);
  sqlite3_finalize(stmt);
  if (!error.empty()) return absl::UnavailableError(error);
  return value;
}

absl::StatusOr<std::string> QueryText(sqlite3* db, const char* sql) {
  sqlite3_stmt* stmt = nullptr;
  int rc = sqlite3_prepare_v2(db, sql, -1, &stmt, nullptr);
  if (rc != SQLITE_OK) return absl::UnavailableError(sqlite3_errmsg(db));
  rc = sqlite3_step(stmt);
  std::string value;
  if (rc == SQLITE_ROW && sqlite3_column_text(stmt, 0) != nullptr) {
    value = reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0));
  }
  std::string error = rc == SQLITE_ROW || rc == SQLITE_DONE ? "" : sqlite3_errmsg(db);
  sqlite3_finalize(stmt);
  if (!error.empty()) return absl::UnavailableError(error);
  return value;
}

}  // namespace sqlite

namespace {

// Schema version 3: one row per frame as of the fold revision, holding the frame's newest
// sample (a static frame's pose at stamp 0; NULLs for a dynamic frame without a sample), and
// the log of the groups since (kLogTable). Version 2 had no log; version 1 kept every sample
// of the history window in a `samples` table. Open migrates both (see Migrate).
constexpr const char* kFramesTable = R"sql(
CREATE TABLE frames (
  name TEXT PRIMARY KEY,
  parent TEXT NOT NULL,
  kind INTEGER NOT NULL,
  ttl_ns INTEGER,
  window_ns INTEGER NOT NULL,
  max_samples INTEGER NOT NULL,
  authority TEXT NOT NULL,
  modified_revision INTEGER NOT NULL,
  last_arrival_ns INTEGER NOT NULL,
  stamp_ns INTEGER,
  rw REAL, rx REAL, ry REAL, rz REAL,
  dw REAL, dx REAL, dy REAL, dz REAL
) WITHOUT ROWID;
)sql";

constexpr const char* kMetaTable = R"sql(
CREATE TABLE meta (
  key TEXT PRIMARY KEY,
  value INTEGER NOT NULL
) WITHOUT ROWID;
INSERT INTO meta VALUES ('revision', 0), ('commit_time_ns', 0);
)sql";

// One row per group committed since the fold revision: the group's last revision, its commit
// time and the after-images of the frames it touched (sqlite_log_images.h).
constexpr const char* kLogTable = R"sql(
CREATE TABLE log (
  revision INTEGER PRIMARY KEY,
  commit_time_ns INTEGER NOT NULL,
  images BLOB NOT NULL
);
)sql";

using sqlite::QueryInt;
using sqlite::QueryText;

// Version 1 -> 2 (then 3, see Migrate): each frame keeps its newest sample.
constexpr const char* kMigrateFromV1 = R"sql(
ALTER TABLE frames RENAME TO frames_v1;
)sql";
constexpr const char* kMigrateFromV1Copy = R"sql(
INSERT INTO frames
SELECT f.name, f.parent, f.kind, f.ttl_ns, f.window_ns, f.max_samples, f.authority,
       f.modified_revision, f.last_arrival_ns,
       s.stamp_ns, s.rw, s.rx, s.ry, s.rz, s.dw, s.dx, s.dy, s.dz
FROM frames_v1 AS f
LEFT JOIN samples AS s ON s.frame = f.name AND s.stamp_ns =
  (SELECT MAX(stamp_ns) FROM samples WHERE frame = f.name);
DROP TABLE frames_v1;
DROP TABLE samples;
)sql";

absl::Status Refuse(const std::string& path, absl::string_view why) {
  return absl::FailedPreconditionError(
      absl::StrCat("store '", path, "' is not usable: ", why,
                   ". frametree will not modify it; move it away or pass another --store"));
}

// Checks what can be checked before SQLite opens the file: it is a regular file, not empty,
// and starts with the SQLite header.
absl::Status CheckExistingFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Refuse(path, "it cannot be read");
  char header[100] = {};
  in.read(header, sizeof(header));
  const std::streamsize got = in.gcount();
  if (got == 0) return Refuse(path, "the file is empty (truncated?)");
  if (got < 16 || std::memcmp(header, "SQLite format 3", 16) != 0) {
    return Refuse(path, "it is not a SQLite database (foreign file)");
  }
  if (got < static_cast<std::streamsize>(sizeof(header))) {
    return Refuse(path, "the file is truncated (shorter than a SQLite header)");
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::unique_ptr<SqliteStore>> SqliteStore::Open(const std::string& path,
                                                               SqliteStoreOptions options) {
  struct stat st;
  const bool exists = ::stat(path.c_str(), &st) == 0;
  if (exists) {
    if (!S_ISREG(st.st_mode)) return Refuse(path, "it is not a regular file");
    FRAMETREE_RETURN_IF_ERROR(CheckExistingFile(path));
  } else {
    // A new store is built under a temporary name and renamed into place once its schema is
    // committed, so a crash while creating it never leaves a half-made file at `path`.
    FRAMETREE_RETURN_IF_ERROR(CreateNew(path));
    return Open(path, options);
  }
  // A store on read-only storage is served read-only: reads work, writes fail (UNAVAILABLE).
  // SQLite opens it as immutable, since its WAL index cannot be created there.
  struct statvfs fs;
  const bool read_only = exists && ::statvfs(path.c_str(), &fs) == 0 && (fs.f_flag & ST_RDONLY);
  sqlite3* db = nullptr;
  int rc = SQLITE_OK;
  if (read_only) {
    // Committed transactions may still be in the WAL, which an immutable open would not see.
    struct stat wal;
    if (::stat((path + "-wal").c_str(), &wal) == 0 && wal.st_size > 0) {
      return Refuse(path,
                    "it is on read-only storage with an unmerged write-ahead log beside it "
                    "(open it once on writable storage)");
    }
    rc = sqlite3_open_v2(absl::StrCat("file:", path, "?immutable=1").c_str(), &db,
                         SQLITE_OPEN_READONLY | SQLITE_OPEN_URI | SQLITE_OPEN_NOMUTEX, nullptr);
  } else {
    // One thread at a time uses the connection (Load before the committer starts, then only
    // the committer): no per-call mutex (SQLite's multi-thread mode).
    rc = sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX, nullptr);
  }
  if (rc != SQLITE_OK) {
    std::string message = db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
    sqlite3_close(db);
    return absl::UnavailableError(absl::StrCat("cannot open store '", path, "': ", message));
  }
  std::unique_ptr<SqliteStore> store(new SqliteStore(path, db));
  int64_t migrate_from = 0;
  store->read_only_ = read_only;
  store->options_ = options;
  store->options_.fold_every_groups = std::max(1, options.fold_every_groups);
  sqlite3_extended_result_codes(db, 1);
  sqlite3_busy_timeout(db, 5000);
  if (exists) {
    absl::StatusOr<int64_t> app = QueryInt(db, "PRAGMA application_id");
    if (!app.ok())
      return Refuse(path, absl::StrCat("SQLite cannot read it: ", app.status().message()));
    if (*app != kApplicationId) {
      return Refuse(
          path,
          absl::StrCat("it is another application's SQLite database (application_id ", *app, ")"));
    }
    absl::StatusOr<int64_t> version = QueryInt(db, "PRAGMA user_version");
    if (!version.ok()) return Refuse(path, version.status().message());
    if (*version != kSchemaVersion && *version != 1 && *version != 2) {
      return Refuse(path, absl::StrCat("its schema version is ", *version, ", this server reads ",
                                       kSchemaVersion, " (and migrates 1 and 2)"));
    }
    if (*version != kSchemaVersion && read_only) {
      return Refuse(path, absl::StrCat("its schema version is ", *version,
                                       ", which this server migrates to ", kSchemaVersion,
                                       ", but it is on read-only storage (open it once on "
                                       "writable storage)"));
    }
    if (*version != kSchemaVersion) migrate_from = *version;
    absl::StatusOr<std::string> check = QueryText(db, "PRAGMA quick_check");
    if (!check.ok() || *check != "ok") {
      return Refuse(path,
                    absl::StrCat("it is corrupt (",
                                 check.ok() ? *check : std::string(check.status().message()), ")"));
    }
    // The tables of its schema version are all there (a file without them would fail later,
    // with a less clear error).
    std::vector<const char*> tables = {"frames", "meta"};
    tables.push_back(*version == 1 ? "samples" : *version == 2 ? nullptr : "log");
    for (const char* table : tables) {
      if (table == nullptr) continue;
      absl::StatusOr<int64_t> found = QueryInt(
          db, absl::StrCat("SELECT COUNT(*) FROM sqlite_schema WHERE type = 'table' AND name = '",
                           table, "'")
                  .c_str());
      if (!found.ok()) return Refuse(path, found.status().message());
      if (*found != 1) {
        return Refuse(path, absl::StrCat("its table '", table, "' is missing (schema version ",
                                         *version, " has the tables frames, meta",
                                         *version == 1   ? " and samples"
                                         : *version == 3 ? " and log"
                                                         : "",
                                         ")"));
      }
    }
  }
  if (read_only) return store;
  FRAMETREE_RETURN_IF_ERROR(store->Exec("PRAGMA journal_mode = WAL"));
  FRAMETREE_RETURN_IF_ERROR(store->Exec("PRAGMA synchronous = FULL"));
  // Every frame's row stays in memory: an Append then reads no page from disk.
  FRAMETREE_RETURN_IF_ERROR(store->Exec("PRAGMA cache_size = -65536"));
  // Debian's SQLite zeroes every freed page (SQLITE_SECURE_DELETE), so a fold would write the
  // log's freed overflow pages again; FAST zeroes deleted content only in pages written anyway.
  FRAMETREE_RETURN_IF_ERROR(store->Exec("PRAGMA secure_delete = FAST"));
  if (migrate_from != 0) FRAMETREE_RETURN_IF_ERROR(store->Migrate(migrate_from));
  FRAMETREE_RETURN_IF_ERROR(store->Prepare());
  if (options.background_checkpoint_pages > 0) {
    FRAMETREE_ASSIGN_OR_RETURN(
        store->checkpointer_,
        SqliteCheckpointer::Attach(path, db, options.background_checkpoint_pages));
  }
  return store;
}

absl::Status SqliteStore::CreateNew(const std::string& path) {
  const std::string tmp = path + ".creating";
  for (const char* suffix : {"", "-wal", "-shm", "-journal"}) std::remove((tmp + suffix).c_str());
  sqlite3* db = nullptr;
  int rc = sqlite3_open_v2(tmp.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr);
  if (rc != SQLITE_OK) {
    std::string message = db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
    sqlite3_close(db);
    return absl::UnavailableError(absl::StrCat("cannot create store '", path, "': ", message));
  }
  SqliteStore store(tmp, db);  // closes the file when done
  FRAMETREE_RETURN_IF_ERROR(store.Exec("PRAGMA synchronous = FULL"));
  FRAMETREE_RETURN_IF_ERROR(store.Exec("BEGIN"));
  FRAMETREE_RETURN_IF_ERROR(store.Exec(kMetaTable));
  FRAMETREE_RETURN_IF_ERROR(store.Exec(kFramesTable));
  FRAMETREE_RETURN_IF_ERROR(store.Exec(kLogTable));
  FRAMETREE_RETURN_IF_ERROR(
      store.Exec(absl::StrCat("PRAGMA application_id = ", kApplicationId).c_str()));
  FRAMETREE_RETURN_IF_ERROR(
      store.Exec(absl::StrCat("PRAGMA user_version = ", kSchemaVersion).c_str()));
  FRAMETREE_RETURN_IF_ERROR(store.Exec("COMMIT"));
  FRAMETREE_RETURN_IF_ERROR(store.Exec("PRAGMA journal_mode = WAL"));
  FRAMETREE_RETURN_IF_ERROR(store.Close());
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    return absl::UnavailableError(absl::StrCat("cannot create store '", path, "': rename from '",
                                               tmp, "' failed: ", std::strerror(errno)));
  }
  return absl::OkStatus();
}

absl::Status SqliteStore::Migrate(int64_t from_version) {
  FRAMETREE_RETURN_IF_ERROR(Exec("BEGIN IMMEDIATE"));
  absl::Status status;
  if (from_version == 1) {
    status = Exec(kMigrateFromV1);
    if (status.ok()) status = Exec(kFramesTable);
    if (status.ok()) status = Exec(kMigrateFromV1Copy);
  }
  // 2 -> 3: an empty log (the frames table holds everything, as of meta's revision).
  if (status.ok()) status = Exec(kLogTable);
  if (status.ok()) status = Exec(absl::StrCat("PRAGMA user_version = ", kSchemaVersion).c_str());
  if (status.ok()) status = Exec("COMMIT");
  if (!status.ok()) {
    Exec("ROLLBACK").IgnoreError();
    return absl::Status(status.code(), absl::StrCat("migrating from schema version ", from_version,
                                                    ": ", status.message()));
  }
  return absl::OkStatus();
}

}  // namespace frametree::store
