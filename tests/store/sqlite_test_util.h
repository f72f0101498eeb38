// Helpers of the SQLite store's tests: temporary store files, plain SQLite access to them,
// comparing what is stored with a tree, and editing log rows.
#ifndef FRAMETREE_TESTS_STORE_SQLITE_TEST_UTIL_H_
#define FRAMETREE_TESTS_STORE_SQLITE_TEST_UTIL_H_

#include <sqlite3.h>
#include <unistd.h>
#include <zlib.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "store/sqlite_store.h"

namespace frametree::store {

inline constexpr TimeNs kT0 = 1'700'000'000'000'000'000;

inline std::string TempPath(const std::string& name) {
  const std::string dir =
      std::filesystem::temp_directory_path() / (absl::StrCat("frametree-store-test-", getpid()));
  std::filesystem::create_directories(dir);
  return dir + "/" + name;
}

inline void RemoveStore(const std::string& path) {
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((path + suffix).c_str());
}

// Runs `sql` on the file through a plain SQLite connection of its own (fixtures; the triggers
// that make one of the store's statements fail).
inline void ExecOn(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* error = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error);
  EXPECT_EQ(rc, SQLITE_OK) << sql << ": " << (error != nullptr ? error : "");
  sqlite3_free(error);
  ASSERT_EQ(sqlite3_close(db), SQLITE_OK);
}

inline void SetUserVersion(const std::string& path, int version) {
  ExecOn(path, absl::StrCat("PRAGMA user_version = ", version));
}

// Runs one statement on the file with a plain SQLite connection; returns the first column of
// the first row (0 without rows).
inline int64_t SqlInt(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK)
      << sqlite3_errmsg(db);
  int64_t value = 0;
  const int rc = sqlite3_step(stmt);
  EXPECT_TRUE(rc == SQLITE_ROW || rc == SQLITE_DONE) << sqlite3_errmsg(db);
  if (rc == SQLITE_ROW) value = sqlite3_column_int64(stmt, 0);
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  return value;
}

inline std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

inline PutFrame Put(std::string name, std::string parent, FrameKind kind,
                    std::vector<PoseInput> poses) {
  PutFrame put;
  put.name = std::move(name);
  put.parent = std::move(parent);
  put.kind = kind;
  put.poses = std::move(poses);
  return put;
}

inline WriteBatch Batch(FrameOp op) {
  WriteBatch batch;
  batch.ops.push_back(std::move(op));
  return batch;
}

// Stored state == the tree's current snapshot: every field of every frame, and its newest
// sample (the store keeps only that one; with `all_samples`, every sample must match, as for
// a tree restored from the store).
inline void ExpectSameState(const PersistedState& stored, const Snapshot& tree,
                            const std::string& when, bool all_samples = false) {
  SCOPED_TRACE(when);
  EXPECT_EQ(stored.revision, tree.revision());
  EXPECT_EQ(stored.commit_time_ns, tree.commit_time_ns());
  std::map<std::string, FrameRecord> want;
  absl::StatusOr<std::vector<FrameRecord>> frames = tree.ListFrames("", true);
  ASSERT_TRUE(frames.ok());
  for (FrameRecord& r : *frames) {
    if (!all_samples && !r.samples.empty()) {
      const std::optional<Sample> newest = tree.NewestSample(r.name);
      ASSERT_TRUE(newest.has_value()) << r.name;
      r.samples = {*newest};
    }
    want[r.name] = std::move(r);
  }
  std::map<std::string, const FrameRecord*> got;
  for (const FrameRecord& r : stored.frames) got[r.name] = &r;
  ASSERT_EQ(got.size(), want.size());
  for (const auto& [name, w] : want) {
    ASSERT_TRUE(got.count(name)) << name;
    const FrameRecord& g = *got[name];
    EXPECT_EQ(g.parent, w.parent) << name;
    EXPECT_EQ(g.kind, w.kind) << name;
    EXPECT_EQ(g.ttl_ns, w.ttl_ns) << name;
    EXPECT_EQ(g.history.window_ns, w.history.window_ns) << name;
    EXPECT_EQ(g.history.max_samples, w.history.max_samples) << name;
    EXPECT_EQ(g.authority, w.authority) << name;
    EXPECT_EQ(g.modified_revision, w.modified_revision) << name;
    EXPECT_EQ(g.last_arrival_ns, w.last_arrival_ns) << name;
    auto stamps = [](const FrameRecord& r) {
      std::string out;
      for (const Sample& x : r.samples) absl::StrAppend(&out, x.stamp_ns - kT0, " ");
      return out;
    };
    ASSERT_EQ(g.samples.size(), w.samples.size())
        << name << ": stored stamps " << stamps(g) << ", tree " << stamps(w) << " (window "
        << w.history.window_ns << ", max " << w.history.max_samples << ")";
    for (size_t i = 0; i < w.samples.size(); ++i) {
      EXPECT_EQ(g.samples[i].stamp_ns, w.samples[i].stamp_ns) << name << " sample " << i;
      // Stored as the same 8 doubles and re-normalised on load: equal to round-off.
      EXPECT_TRUE(g.samples[i].X_PC.IsApprox(w.samples[i].X_PC, 1e-14, 1e-14))
          << name << " sample " << i;
    }
  }
}

// Opens a copy of the store's files as they are on disk right now, as a restart after a crash
// (SIGKILL, power loss) would find them: the main file and the write-ahead log, no -shm.
inline absl::StatusOr<PersistedState> LoadCrashCopy(const std::string& path) {
  const std::string copy = path + ".crash";
  RemoveStore(copy);
  std::filesystem::copy_file(path, copy);
  if (std::filesystem::exists(path + "-wal")) {
    std::filesystem::copy_file(path + "-wal", copy + "-wal");
  }
  absl::StatusOr<PersistedState> state;
  {
    auto store = SqliteStore::Open(copy);
    if (!store.ok()) return store.status();
    state = (*store)->Load();
  }
  RemoveStore(copy);
  return state;
}

// Commits `batch` to the tree and the store as one group.
inline void CommitTo(FrameTree& tree, SqliteStore& store, WriteBatch batch) {
  ASSERT_TRUE(tree.Stage(std::move(batch)).ok());
  ASSERT_TRUE(store.Append({tree.staged_snapshot()}).ok());
  tree.PublishStaged();
}

// Two revisions, each one group: a static root "world", then a static "arm" under it.
inline void CommitWorldAndArm(FrameTree& tree, SqliteStore& store) {
  CommitTo(tree, store, Batch(Put("world", "", FrameKind::kStatic, {PoseInput{}})));
  CommitTo(tree, store,
           Batch(Put("arm", "world", FrameKind::kStatic,
                     {PoseInput{std::nullopt, RigidTransform::FromRotationTranslation(
                                                  Quaternion(1, 0, 0, 0), Vector3(1, 2, 3))}})));
}

// Writes a store whose log holds rows (no fold yet), closing it like a crash; returns the
// revision of the log's last row.
inline int64_t WriteStoreWithLog(const std::string& path) {
  RemoveStore(path);
  SqliteStoreOptions options;
  options.fold_on_close = false;
  auto store = SqliteStore::Open(path, options);
  EXPECT_TRUE(store.ok()) << store.status();
  if (!store.ok()) return 0;
  FrameTree tree;
  CommitWorldAndArm(tree, **store);
  EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM log"), 2);
  return tree.revision();
}

// The checksum a log row of format 2 ends with (see sqlite_log_images.h): zlib's CRC-32 of the
// row's revision and commit time (i64 little-endian each) and the blob's other bytes.
inline uint32_t RowChecksum(int64_t revision, int64_t commit_time_ns, const std::string& body) {
  unsigned char head[16];
  for (int i = 0; i < 8; ++i) {
    head[i] = static_cast<unsigned char>(static_cast<uint64_t>(revision) >> (8 * i));
    head[8 + i] = static_cast<unsigned char>(static_cast<uint64_t>(commit_time_ns) >> (8 * i));
  }
  uLong crc = crc32(0L, Z_NULL, 0);
  crc = crc32(crc, head, sizeof(head));
  crc = crc32(crc, reinterpret_cast<const Bytef*>(body.data()), static_cast<uInt>(body.size()));
  return static_cast<uint32_t>(crc);
}

// How EditLogRow hands the row's blob to the edit: as stored (the edit damages the checksum
// too), or without its checksum, which is computed again for the edited bytes (so that the
// decoder's own checks behind the checksum are reached).
enum class Seal { kAsStored, kReseal };

// Replaces the images of the log row at `revision` with what `edit` makes of them, with a
// plain SQLite connection (closed, so that the file holds everything and no WAL is left).
inline void EditLogRow(const std::string& path, int64_t revision,
                       const std::function<std::string(std::string)>& edit,
                       Seal seal = Seal::kAsStored) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "SELECT images, commit_time_ns FROM log WHERE revision = ?1", -1,
                               &stmt, nullptr),
            SQLITE_OK);
  sqlite3_bind_int64(stmt, 1, revision);
  ASSERT_EQ(sqlite3_step(stmt), SQLITE_ROW);
  std::string blob(static_cast<const char*>(sqlite3_column_blob(stmt, 0)),
                   sqlite3_column_bytes(stmt, 0));
  const int64_t commit_time_ns = sqlite3_column_int64(stmt, 1);
  sqlite3_finalize(stmt);
  if (seal == Seal::kReseal) {
    ASSERT_GE(blob.size(), 9u);
    ASSERT_EQ(RowChecksum(revision, commit_time_ns, blob.substr(0, blob.size() - 4)),
              static_cast<uint32_t>(static_cast<uint8_t>(blob[blob.size() - 4])) |
                  static_cast<uint32_t>(static_cast<uint8_t>(blob[blob.size() - 3])) << 8 |
                  static_cast<uint32_t>(static_cast<uint8_t>(blob[blob.size() - 2])) << 16 |
                  static_cast<uint32_t>(static_cast<uint8_t>(blob[blob.size() - 1])) << 24)
        << "the stored checksum is not the one this test computes";
    blob = edit(blob.substr(0, blob.size() - 4));
    const uint32_t crc = RowChecksum(revision, commit_time_ns, blob);
    for (int i = 0; i < 4; ++i) blob.push_back(static_cast<char>((crc >> (8 * i)) & 0xff));
  } else {
    blob = edit(std::move(blob));
  }
  ASSERT_EQ(
      sqlite3_prepare_v2(db, "UPDATE log SET images = ?2 WHERE revision = ?1", -1, &stmt, nullptr),
      SQLITE_OK);
  sqlite3_bind_int64(stmt, 1, revision);
  sqlite3_bind_blob(stmt, 2, blob.data(), static_cast<int>(blob.size()), SQLITE_TRANSIENT);
  ASSERT_EQ(sqlite3_step(stmt), SQLITE_DONE);
  sqlite3_finalize(stmt);
  ASSERT_EQ(sqlite3_close(db), SQLITE_OK);
}

// Opening and loading the store at `path` fails with DATA_LOSS naming the store, its log row of
// revision 2 as malformed and `reason`, and leaves the file byte for byte as it was.
// Opening the store works, but Load fails with DATA_LOSS naming the store, `what` and `reason`;
// the file is left byte for byte as it was (nothing folds it away).
inline void ExpectLoadRefusedLeavingTheFile(const std::string& path, const std::string& what,
                                            const std::string& reason) {
  const std::string before = ReadBytes(path);
  {
    auto store = SqliteStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    auto state = (*store)->Load();
    ASSERT_EQ(state.status().code(), absl::StatusCode::kDataLoss) << state.status();
    const std::string message(state.status().message());
    EXPECT_NE(message.find(path), std::string::npos) << message;
    EXPECT_NE(message.find(what), std::string::npos) << message;
    EXPECT_NE(message.find(reason), std::string::npos) << message;
  }
  EXPECT_EQ(ReadBytes(path), before);
}

inline void ExpectRow2RefusedLeavingTheFile(const std::string& path, const std::string& reason) {
  ExpectLoadRefusedLeavingTheFile(path, "log row of revision 2 is malformed: ", reason);
}

}  // namespace frametree::store

#endif  // FRAMETREE_TESTS_STORE_SQLITE_TEST_UTIL_H_
