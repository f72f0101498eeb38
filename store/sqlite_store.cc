#include "store/sqlite_store.h"

#include <algorithm>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "frametree/core/status_macros.h"
#include "store/frame_record_codec.h"
#include "store/sqlite_log_images.h"
#include "store/sqlite_statement.h"

namespace frametree::store {
namespace {

using sqlite::QueryInt;
using sqlite::Stmt;

// DATA_LOSS for a row of the store at `path` that this store could not have written; `row`
// names it ("the log row of revision 7").
absl::Status MalformedRow(const std::string& path, absl::string_view row, absl::string_view why) {
  return absl::DataLossError(
      absl::StrCat("store '", path, "': ", row, " is malformed: ", why,
                   ". frametree will not modify it; move it away or pass another --store"));
}

}  // namespace

struct SqliteStore::Statements {
  Stmt begin, commit, rollback;
  Stmt set_meta;
  Stmt upsert_frame, delete_frame;
  Stmt insert_log, clear_log;
};

SqliteStore::SqliteStore(std::string path, sqlite3* db) : path_(std::move(path)), db_(db) {}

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
  checkpointer_.reset();  // first: the last connection to close checkpoints the WAL away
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
  // The columns of the frames table (kFramesTable, sqlite_open.cc), in order.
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
  std::string name = named ? reinterpret_cast<const char*>(sqlite3_column_text(q, kName)) : "";
  // The row's description, formatted only for an error.
  auto malformed = [&](absl::string_view why) {
    return MalformedRow(path_,
                        named
                            ? absl::StrCat("the frames row of frame '", absl::CHexEscape(name), "'")
                            : std::string("the frames row without a name"),
                        why);
  };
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
    absl::StatusOr<RigidTransform> X = RigidTransform::FromStoredDualQuaternion(
        DualQuaternion(Quaternion(d[0], d[1], d[2], d[3]), Quaternion(d[4], d[5], d[6], d[7])));
    if (!X.ok()) {
      return malformed(absl::StrCat("its pose is not a rigid transform: ", X.status().message()));
    }
    r.samples.push_back(Sample{sqlite3_column_int64(q, kStamp), *X});
  }
  if (absl::Status s = CheckStoredFrame(r, "it"); !s.ok()) return malformed(s.message());
  r.name = std::move(name);
  return r;
}

std::string SqliteStore::Incarnation() {
  // Made once, with the file's first load: an integer row of `meta` (older files gain it).
  const std::string fresh = NewIncarnation();
  const int64_t value = static_cast<int64_t>(std::stoull(fresh, nullptr, 16));
  Stmt insert;
  if (insert.Prepare(db_, "INSERT OR IGNORE INTO meta VALUES ('incarnation', ?1)") == SQLITE_OK) {
    (void)insert.Int(1, value).Run();
  }
  absl::StatusOr<int64_t> stored =
      QueryInt(db_, "SELECT value FROM meta WHERE key = 'incarnation'");
  // Unreadable or read-only: a history nobody can resume, as with a memory store.
  if (!stored.ok()) return fresh;
  return absl::StrFormat("%016x", static_cast<uint64_t>(*stored));
}

absl::StatusOr<PersistedState> SqliteStore::Load() {
  if (db_ == nullptr)
    return absl::FailedPreconditionError(absl::StrCat("store '", path_, "' is closed"));
  PersistedState state;
  FRAMETREE_ASSIGN_OR_RETURN(state.revision,
                             QueryInt(db_, "SELECT value FROM meta WHERE key = 'revision'"));
  FRAMETREE_ASSIGN_OR_RETURN(state.commit_time_ns,
                             QueryInt(db_, "SELECT value FROM meta WHERE key = 'commit_time_ns'"));
  // One pass over the table in key order (a WITHOUT ROWID table's order: no sort), into one
  // vector; the log's images then replace, add or remove frames in it (ReadLog).
  std::vector<FrameRecord> frames;
  FRAMETREE_ASSIGN_OR_RETURN(int64_t rows, QueryInt(db_, "SELECT COUNT(*) FROM frames"));
  frames.reserve(static_cast<size_t>(rows));
  Stmt select;
  if (int rc = select.Prepare(db_, "SELECT * FROM frames ORDER BY name"); rc != SQLITE_OK) {
    return Error(rc, "reading frames");
  }
  int rc;
  while ((rc = sqlite3_step(select.get())) == SQLITE_ROW) {
    absl::StatusOr<FrameRecord> r = ReadFrameRow(select.get());
    if (!r.ok()) return r.status();
    frames.push_back(*std::move(r));
  }
  if (rc != SQLITE_DONE) return Error(rc, "reading frames");
  FRAMETREE_RETURN_IF_ERROR(
      ReadLog(state.revision, &frames, &state.revision, &state.commit_time_ns));
  state.frames = std::move(frames);
  // Only once the file was read whole: a file that does not load is left as it was.
  state.incarnation = Incarnation();
  return state;
}

absl::Status SqliteStore::ReadLog(int64_t fold_revision, std::vector<FrameRecord>* frames,
                                  int64_t* revision, TimeNs* commit_time_ns) {
  // Images of frames in `frames` (found by binary search: it is in name order) replace them in
  // place or mark them removed; images of other frames go to `added`. Merged at the end.
  std::vector<bool> removed(frames != nullptr ? frames->size() : 0, false);
  std::map<std::string, FrameRecord> added;
  auto apply = [&](LogImage& image) {
    auto it = std::lower_bound(
        frames->begin(), frames->end(), image.name,
        [](const FrameRecord& r, const std::string& name) { return r.name < name; });
    if (it != frames->end() && it->name == image.name) {
      const size_t at = static_cast<size_t>(it - frames->begin());
      removed[at] = !image.frame;
      if (image.frame) *it = *std::move(image.frame);
    } else if (image.frame) {
      added[image.name] = *std::move(image.frame);
    } else {
      added.erase(image.name);
    }
  };
  log_known_ = false;
  log_groups_ = 0;
  log_bytes_ = 0;
  pending_.clear();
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
      if (frames != nullptr) apply(image);
      pending_.insert(std::move(image.name));
    }
    ++log_groups_;
    log_bytes_ += blob.size();
    if (revision != nullptr) *revision = row_revision;
    if (commit_time_ns != nullptr) *commit_time_ns = sqlite3_column_int64(q, 1);
  }
  if (rc != SQLITE_DONE) return Error(rc, "reading the log");
  log_known_ = true;
  if (frames != nullptr &&
      (!added.empty() || std::find(removed.begin(), removed.end(), true) != removed.end())) {
    std::vector<FrameRecord> merged;
    merged.reserve(frames->size() + added.size());
    auto next = added.begin();
    for (size_t i = 0; i < frames->size(); ++i) {
      FrameRecord& r = (*frames)[i];
      for (; next != added.end() && next->first < r.name; ++next) {
        merged.push_back(std::move(next->second));
      }
      if (!removed[i]) merged.push_back(std::move(r));
    }
    for (; next != added.end(); ++next) merged.push_back(std::move(next->second));
    *frames = std::move(merged);
  }
  return absl::OkStatus();
}

absl::Status SqliteStore::WriteFrames(const Snapshot& after,
                                      absl::Span<const absl::string_view> names) {
  Statements& s = *stmts_;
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
  return absl::OkStatus();
}

absl::Status SqliteStore::Fold(const Snapshot& after, absl::Span<const absl::string_view> also) {
  Statements& s = *stmts_;
  std::vector<absl::string_view> names(also.begin(), also.end());
  names.insert(names.end(), pending_.begin(), pending_.end());
  // In key order: neighbouring rows share pages.
  std::sort(names.begin(), names.end());
  names.erase(std::unique(names.begin(), names.end()), names.end());
  FRAMETREE_RETURN_IF_ERROR(WriteFrames(after, names));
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
  // A fold starts at the fold_every_groups-th group since the last one, or at a group whose
  // images would take the log beyond fold_max_log_bytes; both stay true until it completes
  // (the log only grows until then). While it runs, each group writes at most `budget`
  // pending frames into `frames` (in key order), besides its log row: work in proportion to
  // the group, however much the log holds. The group that can write every frame still pending
  // (its own included) completes the fold instead of writing a log row: it clears the log and
  // moves `meta` to its revision. A group larger than the byte bound with little pending thus
  // folds directly.
  //
  // Crash safety: a fold's partial steps change only rows of frames some log row touched, and
  // they write those frames' newest state; Load replays every log row after meta's revision
  // onto `frames`, and the last row touching a frame holds its newest acknowledged image,
  // whatever its `frames` row says. So a crash at any point (every transaction is atomic)
  // recovers exactly the last acknowledged state; the log is cleared and meta moved only in
  // the transaction that leaves no frame pending, when `frames` alone is that state.
  const size_t budget = options_.fold_step_frames + 2 * touched.size();
  std::vector<absl::string_view> own(touched);
  std::sort(own.begin(), own.end());
  size_t own_new = 0;  // the group's frames not already pending
  for (absl::string_view name : own) own_new += pending_.contains(name) ? 0 : 1;
  bool folding = log_groups_ + 1 >= options_.fold_every_groups;
  bool completes = folding && pending_.size() + own_new <= budget;
  std::string blob;
  if (!completes) {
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
    if (!folding && log_bytes_ + blob.size() > options_.fold_max_log_bytes) {
      folding = true;
      completes = pending_.size() + own_new <= budget;
    }
  }
  // A step of a fold that does not complete: the first `budget` names, in key order, of the
  // pending frames and the group's own.
  std::vector<absl::string_view> step;
  if (folding && !completes) {
    step.reserve(budget);
    auto p = pending_.begin();
    auto o = own.begin();
    while (step.size() < budget && (p != pending_.end() || o != own.end())) {
      if (o == own.end() || (p != pending_.end() && absl::string_view(*p) < *o)) {
        step.push_back(*p++);
      } else {
        if (p != pending_.end() && absl::string_view(*p) == *o) ++p;
        step.push_back(*o++);
      }
    }
  }
  if (int rc = s.begin.Run(); rc != SQLITE_OK) return Error(rc, "starting a transaction");
  absl::Status status;
  if (completes) {
    status = Fold(*after, touched);
  } else {
    status = WriteFrames(*after, step);
    if (status.ok()) {
      if (int rc = s.insert_log.Int(1, after->revision())
                       .Int(2, after->commit_time_ns())
                       .Blob(3, blob)
                       .Run();
          rc != SQLITE_OK) {
        status = Error(rc, "writing the log");
      }
    }
  }
  if (status.ok()) {
    if (int rc = s.commit.Run(); rc != SQLITE_OK) status = Error(rc, "committing");
  }
  if (!status.ok()) {
    s.rollback.Run();
    return status;
  }
  if (completes) {
    log_groups_ = 0;
    log_bytes_ = 0;
    pending_.clear();
  } else {
    ++log_groups_;
    log_bytes_ += blob.size();
    // The step's names first: they may point into pending_.
    std::vector<std::string> written(step.begin(), step.end());
    for (absl::string_view name : own) pending_.emplace(name);
    for (const std::string& name : written) pending_.erase(name);
  }
  last_appended_ = after;
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<LocalStore>> OpenStore(const std::string& spec) {
  if (spec == "memory") return std::make_unique<MemoryStore>();
  if (spec.empty()) {
    return absl::InvalidArgumentError("--store: empty; give 'memory' or a file path");
  }
  FRAMETREE_ASSIGN_OR_RETURN(std::unique_ptr<SqliteStore> store, SqliteStore::Open(spec));
  return store;
}

}  // namespace frametree::store
