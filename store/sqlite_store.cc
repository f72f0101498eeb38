#include "store/sqlite_store.h"

#include <sqlite3.h>
#include <sys/stat.h>
#include <sys/statvfs.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <optional>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "frametree/core/status_macros.h"

namespace frametree::store {
namespace {

// A prepared statement, reset after each use.
class Stmt {
 public:
  Stmt() = default;
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  ~Stmt() { sqlite3_finalize(stmt_); }
  int Prepare(sqlite3* db, const char* sql) {
    return sqlite3_prepare_v3(db, sql, -1, SQLITE_PREPARE_PERSISTENT, &stmt_, nullptr);
  }
  sqlite3_stmt* get() { return stmt_; }
  // The text must outlive the statement's next Run() (it is not copied).
  Stmt& Text(int i, absl::string_view s) {
    sqlite3_bind_text(stmt_, i, s.data(), static_cast<int>(s.size()), SQLITE_STATIC);
    return *this;
  }
  Stmt& Int(int i, int64_t v) {
    sqlite3_bind_int64(stmt_, i, v);
    return *this;
  }
  Stmt& Real(int i, double v) {
    sqlite3_bind_double(stmt_, i, v);
    return *this;
  }
  Stmt& Null(int i) {
    sqlite3_bind_null(stmt_, i);
    return *this;
  }
  // Runs a statement that returns no rows; returns the SQLite result code.
  int Run() {
    const int rc = sqlite3_step(stmt_);
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
    return rc == SQLITE_DONE || rc == SQLITE_ROW ? SQLITE_OK : rc;
  }

 private:
  sqlite3_stmt* stmt_ = nullptr;
};

// Schema version 2: one row per frame, holding the frame's newest sample (a static frame's
// pose at stamp 0; NULLs for a dynamic frame without a sample). Version 1 kept every sample
// of the history window in a `samples` table; Open migrates such a file (see MigrateFromV1).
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

// Version 1 -> 2, in one transaction: each frame keeps its newest sample.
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

}  // namespace

struct SqliteStore::Statements {
  Stmt begin, commit, rollback;
  Stmt set_meta;
  Stmt upsert_frame, delete_frame;
};

absl::StatusOr<std::unique_ptr<SqliteStore>> SqliteStore::Open(const std::string& path) {
  struct stat st;
  const bool exists = ::stat(path.c_str(), &st) == 0;
  if (exists) {
    if (!S_ISREG(st.st_mode)) return Refuse(path, "it is not a regular file");
    FRAMETREE_RETURN_IF_ERROR(CheckExistingFile(path));
  } else {
    // A new store is built under a temporary name and renamed into place once its schema is
    // committed, so a crash while creating it never leaves a half-made file at `path`.
    FRAMETREE_RETURN_IF_ERROR(CreateNew(path));
    return Open(path);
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
  bool needs_migration = false;
  store->read_only_ = read_only;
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
    if (*version != kSchemaVersion && *version != 1) {
      return Refuse(path, absl::StrCat("its schema version is ", *version, ", this server reads ",
                                       kSchemaVersion, " (and migrates 1)"));
    }
    if (*version == 1 && read_only) {
      return Refuse(path,
                    "its schema version is 1, which this server migrates to 2, but it is on "
                    "read-only storage (open it once on writable storage)");
    }
    needs_migration = *version == 1;
    absl::StatusOr<std::string> check = QueryText(db, "PRAGMA quick_check");
    if (!check.ok() || *check != "ok") {
      return Refuse(path,
                    absl::StrCat("it is corrupt (",
                                 check.ok() ? *check : std::string(check.status().message()), ")"));
    }
  }
  if (read_only) return store;
  FRAMETREE_RETURN_IF_ERROR(store->Exec("PRAGMA journal_mode = WAL"));
  FRAMETREE_RETURN_IF_ERROR(store->Exec("PRAGMA synchronous = FULL"));
  // Every frame's row stays in memory: an Append then reads no page from disk.
  FRAMETREE_RETURN_IF_ERROR(store->Exec("PRAGMA cache_size = -65536"));
  if (needs_migration) FRAMETREE_RETURN_IF_ERROR(store->MigrateFromV1());
  FRAMETREE_RETURN_IF_ERROR(store->Prepare());
  return store;
}

SqliteStore::SqliteStore(std::string path, sqlite3* db) : path_(std::move(path)), db_(db) {}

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
  FRAMETREE_RETURN_IF_ERROR(
      store.Exec(absl::StrCat("PRAGMA application_id = ", kApplicationId).c_str()));
  FRAMETREE_RETURN_IF_ERROR(
      store.Exec(absl::StrCat("PRAGMA user_version = ", kSchemaVersion).c_str()));
  FRAMETREE_RETURN_IF_ERROR(store.Exec("COMMIT"));
  FRAMETREE_RETURN_IF_ERROR(store.Exec("PRAGMA journal_mode = WAL"));
  store.Close();
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    return absl::UnavailableError(absl::StrCat("cannot create store '", path, "': rename from '",
                                               tmp, "' failed: ", std::strerror(errno)));
  }
  return absl::OkStatus();
}

void SqliteStore::Close() {
  stmts_.reset();
  sqlite3_close(db_);
  db_ = nullptr;
}

SqliteStore::~SqliteStore() { Close(); }

absl::Status SqliteStore::Error(int rc, const char* what) const {
  const std::string message =
      absl::StrCat("store '", path_, "': ", what, ": ", sqlite3_errmsg(db_));
  switch (rc & 0xff) {
    case SQLITE_FULL:
      return absl::ResourceExhaustedError(message);
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return absl::DataLossError(message);
    default:  // SQLITE_READONLY, SQLITE_IOERR, SQLITE_CANTOPEN, SQLITE_BUSY, ...
      return absl::UnavailableError(message);
  }
}

absl::Status SqliteStore::Exec(const char* sql) {
  char* error = nullptr;
  const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &error);
  sqlite3_free(error);
  return rc == SQLITE_OK ? absl::OkStatus() : Error(rc, "executing SQL");
}

absl::Status SqliteStore::MigrateFromV1() {
  FRAMETREE_RETURN_IF_ERROR(Exec("BEGIN IMMEDIATE"));
  absl::Status status = Exec(kMigrateFromV1);
  if (status.ok()) status = Exec(kFramesTable);
  if (status.ok()) status = Exec(kMigrateFromV1Copy);
  if (status.ok()) status = Exec(absl::StrCat("PRAGMA user_version = ", kSchemaVersion).c_str());
  if (status.ok()) status = Exec("COMMIT");
  if (!status.ok()) {
    Exec("ROLLBACK").IgnoreError();
    return absl::Status(status.code(),
                        absl::StrCat("migrating from schema version 1: ", status.message()));
  }
  return absl::OkStatus();
}

absl::Status SqliteStore::Prepare() {
  stmts_ = std::make_unique<Statements>();
  Statements& s = *stmts_;
  struct Entry {
    Stmt* stmt;
    const char* sql;
  };
  for (const Entry& e : {
           Entry{&s.begin, "BEGIN IMMEDIATE"},
           Entry{&s.commit, "COMMIT"},
           Entry{&s.rollback, "ROLLBACK"},
           Entry{&s.set_meta, "UPDATE meta SET value = ?2 WHERE key = ?1"},
           Entry{&s.upsert_frame,
                 "INSERT OR REPLACE INTO frames VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, "
                 "?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18)"},
           Entry{&s.delete_frame, "DELETE FROM frames WHERE name = ?1"},
       }) {
    const int rc = e.stmt->Prepare(db_, e.sql);
    if (rc != SQLITE_OK) return Error(rc, "preparing statements");
  }
  return absl::OkStatus();
}

absl::StatusOr<PersistedState> SqliteStore::Load() {
  PersistedState state;
  FRAMETREE_ASSIGN_OR_RETURN(state.revision,
                             QueryInt(db_, "SELECT value FROM meta WHERE key = 'revision'"));
  FRAMETREE_ASSIGN_OR_RETURN(state.commit_time_ns,
                             QueryInt(db_, "SELECT value FROM meta WHERE key = 'commit_time_ns'"));
  Stmt frames;
  if (int rc = frames.Prepare(db_, "SELECT * FROM frames ORDER BY name"); rc != SQLITE_OK) {
    return Error(rc, "reading frames");
  }
  int rc;
  while ((rc = sqlite3_step(frames.get())) == SQLITE_ROW) {
    sqlite3_stmt* q = frames.get();
    FrameRecord r;
    r.name = reinterpret_cast<const char*>(sqlite3_column_text(q, 0));
    r.parent = reinterpret_cast<const char*>(sqlite3_column_text(q, 1));
    r.kind = sqlite3_column_int(q, 2) == 0 ? FrameKind::kStatic : FrameKind::kDynamic;
    if (sqlite3_column_type(q, 3) != SQLITE_NULL) r.ttl_ns = sqlite3_column_int64(q, 3);
    r.history.window_ns = sqlite3_column_int64(q, 4);
    r.history.max_samples = sqlite3_column_int(q, 5);
    r.authority = reinterpret_cast<const char*>(sqlite3_column_text(q, 6));
    r.modified_revision = sqlite3_column_int64(q, 7);
    r.last_arrival_ns = sqlite3_column_int64(q, 8);
    if (sqlite3_column_type(q, 9) != SQLITE_NULL) {
      const Quaternion real(sqlite3_column_double(q, 10), sqlite3_column_double(q, 11),
                            sqlite3_column_double(q, 12), sqlite3_column_double(q, 13));
      const Quaternion dual(sqlite3_column_double(q, 14), sqlite3_column_double(q, 15),
                            sqlite3_column_double(q, 16), sqlite3_column_double(q, 17));
      absl::StatusOr<RigidTransform> X =
          RigidTransform::FromDualQuaternion(DualQuaternion(real, dual));
      if (!X.ok()) {
        return absl::DataLossError(
            absl::StrCat("store '", path_, "': the pose of frame '", r.name,
                         "' is not a rigid transform: ", X.status().message()));
      }
      r.samples.push_back(Sample{sqlite3_column_int64(q, 9), *X});
    } else if (r.kind == FrameKind::kStatic) {
      return absl::DataLossError(
          absl::StrCat("store '", path_, "': static frame '", r.name, "' has no pose"));
    }
    state.frames.push_back(std::move(r));
  }
  if (rc != SQLITE_DONE) return Error(rc, "reading frames");
  return state;
}

absl::Status SqliteStore::Append(absl::Span<const std::shared_ptr<const Snapshot>> revisions) {
  if (revisions.empty()) return absl::OkStatus();
  if (read_only_) {
    return absl::UnavailableError(
        absl::StrCat("store '", path_,
                     "' is on read-only storage: writes are refused; restart the server "
                     "once the storage is writable"));
  }
  Statements& s = *stmts_;
  if (int rc = s.begin.Run(); rc != SQLITE_OK) return Error(rc, "starting a transaction");
  auto fail = [&](int rc, const char* what) {
    absl::Status status = Error(rc, what);
    s.rollback.Run();
    return status;
  };
  // Each frame a revision of the group changed, as it stands after the last revision, with its
  // newest sample (or its row deleted).
  std::vector<absl::string_view> touched;
  for (const std::shared_ptr<const Snapshot>& revision : revisions) {
    for (const FrameChange& change : revision->event()->changes) touched.push_back(change.frame);
  }
  std::sort(touched.begin(), touched.end());
  touched.erase(std::unique(touched.begin(), touched.end()), touched.end());
  const Snapshot& after = *revisions.back();
  for (absl::string_view name : touched) {
    absl::StatusOr<FrameRecord> record = after.GetFrame(name, /*with_samples=*/false);
    if (!record.ok()) {  // deleted or expired
      if (int rc = s.delete_frame.Text(1, name).Run(); rc != SQLITE_OK) {
        return fail(rc, "deleting a frame");
      }
      continue;
    }
    Stmt& up = s.upsert_frame;
    up.Text(1, record->name)
        .Text(2, record->parent)
        .Int(3, record->kind == FrameKind::kStatic ? 0 : 1)
        .Int(5, record->history.window_ns)
        .Int(6, record->history.max_samples)
        .Text(7, record->authority)
        .Int(8, record->modified_revision)
        .Int(9, record->last_arrival_ns);
    if (record->ttl_ns) {
      up.Int(4, *record->ttl_ns);
    } else {
      up.Null(4);
    }
    // Unbound parameters are NULL (Run clears the bindings): a dynamic frame without a sample.
    if (std::optional<Sample> newest = after.NewestSample(name)) {
      const DualQuaternion& q = newest->X_PC.dual_quaternion();
      up.Int(10, newest->stamp_ns)
          .Real(11, q.real().w())
          .Real(12, q.real().x())
          .Real(13, q.real().y())
          .Real(14, q.real().z())
          .Real(15, q.dual().w())
          .Real(16, q.dual().x())
          .Real(17, q.dual().y())
          .Real(18, q.dual().z());
    }
    if (int rc = up.Run(); rc != SQLITE_OK) return fail(rc, "writing a frame");
  }
  if (int rc = s.set_meta.Text(1, "revision").Int(2, after.revision()).Run(); rc != SQLITE_OK) {
    return fail(rc, "writing the revision");
  }
  if (int rc = s.set_meta.Text(1, "commit_time_ns").Int(2, after.commit_time_ns()).Run();
      rc != SQLITE_OK) {
    return fail(rc, "writing the revision");
  }
  if (int rc = s.commit.Run(); rc != SQLITE_OK) return fail(rc, "committing");
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<Store>> OpenStore(const std::string& spec) {
  if (spec == "memory") return std::make_unique<MemoryStore>();
  if (spec.empty()) {
    return absl::InvalidArgumentError("--store: empty; give 'memory' or a file path");
  }
  FRAMETREE_ASSIGN_OR_RETURN(std::unique_ptr<SqliteStore> store, SqliteStore::Open(spec));
  return store;
}

}  // namespace frametree::store
