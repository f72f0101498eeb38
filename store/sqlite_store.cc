#include "store/sqlite_store.h"

#include <sqlite3.h>
#include <sys/stat.h>
#include <sys/statvfs.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <utility>
#include <vector>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "frametree/core/status_macros.h"
#include "store/frame_record_codec.h"
#include "store/sqlite_log_images.h"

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
  // The bytes must outlive the statement's next Run() (they are not copied).
  Stmt& Blob(int i, absl::string_view b) {
    sqlite3_bind_blob(stmt_, i, b.data(), static_cast<int>(b.size()), SQLITE_STATIC);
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

// DATA_LOSS for a row of the store at `path` that this store could not have written; `row`
// names it ("the log row of revision 7").
absl::Status MalformedRow(const std::string& path, absl::string_view row, absl::string_view why) {
  return absl::DataLossError(
      absl::StrCat("store '", path, "': ", row, " is malformed: ", why,
                   ". frametree will not modify it; move it away or pass another --store"));
}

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
  Stmt insert_log, clear_log;
};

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
  // Debian's SQLite zeroes every freed page (SQLITE_SECURE_DELETE), which made each fold write
  // the log's ~800 freed overflow pages again; FAST zeroes deleted content only in pages that
  // are written anyway.
  FRAMETREE_RETURN_IF_ERROR(store->Exec("PRAGMA secure_delete = FAST"));
  if (migrate_from != 0) FRAMETREE_RETURN_IF_ERROR(store->Migrate(migrate_from));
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

absl::Status SqliteStore::Close() {
  if (db_ == nullptr) return absl::OkStatus();
  // A clean close folds the log, so that the next start replays nothing (recovery does not
  // depend on it: a crash leaves the log, which Load replays). Only if this connection
  // appended: the fold writes the frames as they stand in the last appended snapshot, which a
  // connection that only loaded does not have (its log stays for the next start to replay),
  // and a store whose Load failed is left as it is.
  absl::Status status;
  if (stmts_ != nullptr && options_.fold_on_close && last_appended_ != nullptr && log_groups_ > 0 &&
      !read_only_) {
    Statements& s = *stmts_;
    if (int rc = s.begin.Run(); rc != SQLITE_OK) {
      status = Error(rc, "starting the fold on close");
    } else {
      status = Fold(*last_appended_, {});
      if (status.ok()) {
        if (int rc = s.commit.Run(); rc != SQLITE_OK) status = Error(rc, "committing the fold");
      }
      if (status.ok()) {
        log_groups_ = 0;
      } else {
        s.rollback.Run();  // the log stays, and replays on the next start
      }
    }
    if (!status.ok()) {
      status = absl::Status(status.code(), absl::StrCat("folding the log on close (left for the "
                                                        "next start to replay): ",
                                                        status.message()));
    }
  }
  last_appended_.reset();
  stmts_.reset();
  sqlite3_close(db_);
  db_ = nullptr;
  return status;
}

// store/ cannot log (it depends on core only, not on server/log.h): a failed fold on close is
// only returned by Close(), which the destructor ignores. Nothing is lost: the log replays.
SqliteStore::~SqliteStore() { Close().IgnoreError(); }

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
           Entry{&s.insert_log, "INSERT INTO log VALUES (?1, ?2, ?3)"},
           Entry{&s.clear_log, "DELETE FROM log"},
       }) {
    const int rc = e.stmt->Prepare(db_, e.sql);
    if (rc != SQLITE_OK) return Error(rc, "preparing statements");
  }
  return absl::OkStatus();
}

absl::StatusOr<FrameRecord> SqliteStore::ReadFrameRow(sqlite3_stmt* q) const {
  // The columns of kFramesTable, in order.
  enum Column {
    kName,
    kParent,
    kKind,
    kTtl,
    kWindow,
    kMaxSamples,
    kAuthority,
    kModified,
    kArrival,
    kStamp,
    kPose
  };
  const bool named = sqlite3_column_type(q, kName) == SQLITE_TEXT;
  const std::string name =
      named ? reinterpret_cast<const char*>(sqlite3_column_text(q, kName)) : "";
  const std::string row =
      named ? absl::StrCat("the frames row of frame '", absl::CHexEscape(name), "'")
            : std::string("the frames row without a name");
  auto malformed = [&](absl::string_view why) { return MalformedRow(path_, row, why); };
  if (!named) return malformed("its name is not text");
  auto is = [q](int column, int type) { return sqlite3_column_type(q, column) == type; };
  const char* columns[] = {"name",
                           "parent",
                           "kind",
                           "ttl_ns",
                           "window_ns",
                           "max_samples",
                           "authority",
                           "modified_revision",
                           "last_arrival_ns",
                           "stamp_ns"};
  for (int c : {kParent, kAuthority}) {
    if (!is(c, SQLITE_TEXT)) return malformed(absl::StrCat(columns[c], " is not text"));
  }
  for (int c : {kKind, kWindow, kMaxSamples, kModified, kArrival}) {
    if (!is(c, SQLITE_INTEGER)) return malformed(absl::StrCat(columns[c], " is not an integer"));
  }
  for (int c : {kTtl, kStamp}) {
    if (!is(c, SQLITE_INTEGER) && !is(c, SQLITE_NULL)) {
      return malformed(absl::StrCat(columns[c], " is neither an integer nor NULL"));
    }
  }
  FrameRecord r;
  r.name = name;
  r.parent = reinterpret_cast<const char*>(sqlite3_column_text(q, kParent));
  const int64_t kind = sqlite3_column_int64(q, kKind);
  if (kind != 0 && kind != 1) return malformed(absl::StrCat("unknown kind ", kind));
  r.kind = kind == 0 ? FrameKind::kStatic : FrameKind::kDynamic;
  if (!is(kTtl, SQLITE_NULL)) r.ttl_ns = sqlite3_column_int64(q, kTtl);
  r.history.window_ns = sqlite3_column_int64(q, kWindow);
  const int64_t max_samples = sqlite3_column_int64(q, kMaxSamples);
  if (max_samples > std::numeric_limits<int32_t>::max()) {
    return malformed(absl::StrCat("history max_samples ", max_samples, " is out of range"));
  }
  r.history.max_samples = static_cast<int32_t>(max_samples);
  r.authority = reinterpret_cast<const char*>(sqlite3_column_text(q, kAuthority));
  r.modified_revision = sqlite3_column_int64(q, kModified);
  r.last_arrival_ns = sqlite3_column_int64(q, kArrival);
  if (!is(kStamp, SQLITE_NULL)) {
    double d[8];
    for (int i = 0; i < 8; ++i) {
      if (!is(kPose + i, SQLITE_FLOAT)) {
        return malformed(absl::StrCat("pose component ", i + 1, " of 8 is not a real number"));
      }
      d[i] = sqlite3_column_double(q, kPose + i);
    }
    absl::StatusOr<RigidTransform> X = RigidTransform::FromDualQuaternion(
        DualQuaternion(Quaternion(d[0], d[1], d[2], d[3]), Quaternion(d[4], d[5], d[6], d[7])));
    if (!X.ok()) {
      return malformed(absl::StrCat("its pose is not a rigid transform: ", X.status().message()));
    }
    r.samples.push_back(Sample{sqlite3_column_int64(q, kStamp), *X});
  }
  if (absl::Status s = CheckStoredFrame(r, "it"); !s.ok()) return malformed(s.message());
  return r;
}

absl::StatusOr<PersistedState> SqliteStore::Load() {
  if (db_ == nullptr)
    return absl::FailedPreconditionError(absl::StrCat("store '", path_, "' is closed"));
  PersistedState state;
  FRAMETREE_ASSIGN_OR_RETURN(state.revision,
                             QueryInt(db_, "SELECT value FROM meta WHERE key = 'revision'"));
  FRAMETREE_ASSIGN_OR_RETURN(state.commit_time_ns,
                             QueryInt(db_, "SELECT value FROM meta WHERE key = 'commit_time_ns'"));
  std::map<std::string, FrameRecord> frames;
  Stmt select;
  if (int rc = select.Prepare(db_, "SELECT * FROM frames"); rc != SQLITE_OK) {
    return Error(rc, "reading frames");
  }
  int rc;
  while ((rc = sqlite3_step(select.get())) == SQLITE_ROW) {
    absl::StatusOr<FrameRecord> r = ReadFrameRow(select.get());
    if (!r.ok()) return r.status();
    std::string name = r->name;
    frames.emplace(std::move(name), *std::move(r));
  }
  if (rc != SQLITE_DONE) return Error(rc, "reading frames");
  FRAMETREE_RETURN_IF_ERROR(
      ReadLog(state.revision, &frames, &state.revision, &state.commit_time_ns));
  state.frames.reserve(frames.size());
  for (auto& [name, record] : frames) state.frames.push_back(std::move(record));
  return state;
}

absl::Status SqliteStore::ReadLog(int64_t fold_revision, std::map<std::string, FrameRecord>* frames,
                                  int64_t* revision, TimeNs* commit_time_ns) {
  log_known_ = false;
  log_groups_ = 0;
  log_bytes_ = 0;
  log_frames_.clear();
  Stmt select;
  if (int rc = select.Prepare(db_,
                              "SELECT revision, commit_time_ns, images FROM log ORDER BY "
                              "revision");
      rc != SQLITE_OK) {
    return Error(rc, "reading the log");
  }
  int rc;
  int64_t previous = fold_revision;
  while ((rc = sqlite3_step(select.get())) == SQLITE_ROW) {
    sqlite3_stmt* q = select.get();
    const int64_t row_revision = sqlite3_column_int64(q, 0);
    auto malformed = [&](absl::string_view why) {
      return MalformedRow(path_, absl::StrCat("the log row of revision ", row_revision), why);
    };
    if (row_revision <= previous) {
      return malformed(absl::StrCat(
          "its revision is not after ", previous,
          row_revision <= fold_revision ? " (the folded revision)" : " (the row before it)"));
    }
    previous = row_revision;
    const char* data = static_cast<const char*>(sqlite3_column_blob(q, 2));
    const absl::string_view blob(data, data == nullptr ? 0 : sqlite3_column_bytes(q, 2));
    absl::StatusOr<std::vector<LogImage>> images =
        ReadLogImages(blob, row_revision, sqlite3_column_int64(q, 1));
    if (!images.ok()) return malformed(images.status().message());
    for (LogImage& image : *images) {
      if (frames != nullptr) {
        if (image.frame) {
          (*frames)[image.name] = *std::move(image.frame);
        } else {
          frames->erase(image.name);
        }
      }
      log_frames_.insert(std::move(image.name));
    }
    ++log_groups_;
    log_bytes_ += blob.size();
    if (revision != nullptr) *revision = row_revision;
    if (commit_time_ns != nullptr) *commit_time_ns = sqlite3_column_int64(q, 1);
  }
  if (rc != SQLITE_DONE) return Error(rc, "reading the log");
  log_known_ = true;
  return absl::OkStatus();
}

absl::Status SqliteStore::Fold(const Snapshot& after, absl::Span<const absl::string_view> also) {
  Statements& s = *stmts_;
  std::vector<absl::string_view> names(also.begin(), also.end());
  names.insert(names.end(), log_frames_.begin(), log_frames_.end());
  // In key order: neighbouring rows share pages.
  std::sort(names.begin(), names.end());
  names.erase(std::unique(names.begin(), names.end()), names.end());
  for (absl::string_view name : names) {
    absl::StatusOr<FrameRecord> record = after.GetFrame(name, /*with_samples=*/false);
    if (!record.ok()) {  // deleted or expired
      if (int rc = s.delete_frame.Text(1, name).Run(); rc != SQLITE_OK) {
        return Error(rc, "deleting a frame");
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
    if (int rc = up.Run(); rc != SQLITE_OK) return Error(rc, "writing a frame");
  }
  if (log_groups_ > 0) {
    if (int rc = s.clear_log.Run(); rc != SQLITE_OK) return Error(rc, "clearing the log");
  }
  if (int rc = s.set_meta.Text(1, "revision").Int(2, after.revision()).Run(); rc != SQLITE_OK) {
    return Error(rc, "writing the revision");
  }
  if (int rc = s.set_meta.Text(1, "commit_time_ns").Int(2, after.commit_time_ns()).Run();
      rc != SQLITE_OK) {
    return Error(rc, "writing the revision");
  }
  return absl::OkStatus();
}

absl::Status SqliteStore::Append(absl::Span<const std::shared_ptr<const Snapshot>> revisions) {
  if (revisions.empty()) return absl::OkStatus();
  if (db_ == nullptr) {
    return absl::FailedPreconditionError(absl::StrCat("store '", path_, "' is closed"));
  }
  if (read_only_) {
    return absl::UnavailableError(
        absl::StrCat("store '", path_,
                     "' is on read-only storage: writes are refused; restart the server "
                     "once the storage is writable"));
  }
  if (!log_known_) {  // Append before Load: learn what the log holds
    FRAMETREE_ASSIGN_OR_RETURN(int64_t fold_revision,
                               QueryInt(db_, "SELECT value FROM meta WHERE key = 'revision'"));
    FRAMETREE_RETURN_IF_ERROR(ReadLog(fold_revision, nullptr, nullptr, nullptr));
  }
  Statements& s = *stmts_;
  // Each frame a revision of the group changed; its after-image is taken from the last
  // revision (with its newest sample, or a tombstone).
  size_t changes = 0;
  for (const std::shared_ptr<const Snapshot>& revision : revisions) {
    changes += revision->event()->changes.size();
  }
  absl::flat_hash_set<absl::string_view> seen;
  seen.reserve(changes);
  std::vector<absl::string_view> touched;  // in no particular order
  touched.reserve(changes);
  for (const std::shared_ptr<const Snapshot>& revision : revisions) {
    for (const FrameChange& change : revision->event()->changes) {
      if (seen.insert(change.frame).second) touched.push_back(change.frame);
    }
  }
  const std::shared_ptr<const Snapshot>& after = revisions.back();
  // The fold_every_groups-th group folds; so does a group whose images would take the log
  // beyond fold_max_log_bytes (a group larger than the bound folds directly).
  bool fold = log_groups_ + 1 >= options_.fold_every_groups;
  std::string blob;
  if (!fold) {
    LogImagesWriter writer(touched.size());
    for (absl::string_view name : touched) {
      absl::StatusOr<FrameRecord> record = after->GetFrame(name, /*with_samples=*/false);
      if (record.ok()) {
        writer.Frame(*record, after->NewestSample(name));
      } else {  // deleted or expired
        writer.Tombstone(name);
      }
    }
    blob = writer.Finish(after->revision(), after->commit_time_ns());
    fold = log_bytes_ + blob.size() > options_.fold_max_log_bytes;
  }
  if (int rc = s.begin.Run(); rc != SQLITE_OK) return Error(rc, "starting a transaction");
  absl::Status status;
  if (fold) {
    status = Fold(*after, touched);
  } else if (int rc = s.insert_log.Int(1, after->revision())
                          .Int(2, after->commit_time_ns())
                          .Blob(3, blob)
                          .Run();
             rc != SQLITE_OK) {
    status = Error(rc, "writing the log");
  }
  if (status.ok()) {
    if (int rc = s.commit.Run(); rc != SQLITE_OK) status = Error(rc, "committing");
  }
  if (!status.ok()) {
    s.rollback.Run();
    return status;
  }
  if (fold) {
    log_groups_ = 0;
    log_bytes_ = 0;
    log_frames_.clear();
  } else {
    ++log_groups_;
    log_bytes_ += blob.size();
    for (absl::string_view name : touched) log_frames_.emplace(name);
  }
  last_appended_ = after;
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
