// SQLite helpers of the SQLite store: a prepared statement, one-value queries.
#ifndef FRAMETREE_STORE_SQLITE_STATEMENT_H_
#define FRAMETREE_STORE_SQLITE_STATEMENT_H_

#include <sqlite3.h>

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace frametree::store::sqlite {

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

// The first column of the first row of `sql` (0 without rows); UNAVAILABLE with SQLite's
// message on error.
absl::StatusOr<int64_t> QueryInt(sqlite3* db, const char* sql);
absl::StatusOr<std::string> QueryText(sqlite3* db, const char* sql);

}  // namespace frametree::store::sqlite

#endif  // FRAMETREE_STORE_SQLITE_STATEMENT_H_
