// The SQLite store: schema checks and migrations on open, the write-behind log (replay, folds,
// malformed rows), and a model-based test in which random operation sequences go through the
// frame tree (the model) and the store, with the stored contents compared to the tree after
// every step, after a simulated crash and after reopening the file.
#include "store/sqlite_store.h"

#include <sqlite3.h>
#include <unistd.h>
#include <zlib.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"

namespace frametree::store {
namespace {

constexpr TimeNs kT0 = 1'700'000'000'000'000'000;

std::string TempPath(const std::string& name) {
  const std::string dir =
      std::filesystem::temp_directory_path() / (absl::StrCat("frametree-store-test-", getpid()));
  std::filesystem::create_directories(dir);
  return dir + "/" + name;
}

void RemoveStore(const std::string& path) {
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((path + suffix).c_str());
}

// Runs `sql` on the file through a plain SQLite connection of its own (fixtures; the triggers
// that make one of the store's statements fail).
void ExecOn(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* error = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error);
  EXPECT_EQ(rc, SQLITE_OK) << sql << ": " << (error != nullptr ? error : "");
  sqlite3_free(error);
  ASSERT_EQ(sqlite3_close(db), SQLITE_OK);
}

void SetUserVersion(const std::string& path, int version) {
  ExecOn(path, absl::StrCat("PRAGMA user_version = ", version));
}

// Runs one statement on the file with a plain SQLite connection; returns the first column of
// the first row (0 without rows).
int64_t SqlInt(const std::string& path, const std::string& sql) {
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

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

TEST(SqliteStore, NewStoreIsEmptyAndReopens) {
  const std::string path = TempPath("new.db");
  RemoveStore(path);
  {
    auto store = SqliteStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    auto state = (*store)->Load();
    ASSERT_TRUE(state.ok()) << state.status();
    EXPECT_EQ(state->revision, 0);
    EXPECT_TRUE(state->frames.empty());
  }
  auto again = SqliteStore::Open(path);
  EXPECT_TRUE(again.ok()) << again.status();
  RemoveStore(path);
}

TEST(SqliteStore, RefusesAnotherSchemaVersionWithoutTouchingIt) {
  const std::string path = TempPath("version.db");
  RemoveStore(path);
  { ASSERT_TRUE(SqliteStore::Open(path).ok()); }
  SetUserVersion(path, SqliteStore::kSchemaVersion + 1);
  const auto size = std::filesystem::file_size(path);
  auto store = SqliteStore::Open(path);
  ASSERT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(store.status().message().find(
                absl::StrCat("schema version is ", SqliteStore::kSchemaVersion + 1)),
            std::string::npos)
      << store.status();
  EXPECT_EQ(std::filesystem::file_size(path), size);
  RemoveStore(path);
}

// Opens the migration fixture at `path` twice (the first open migrates it) and checks what
// both fixtures hold: `world` (static), `arm` (dynamic, newest sample at stamp 30, t = (4, 0, 0),
// last changed at `arm_revision`) and `idle` (dynamic, no sample), at `revision`.
void ExpectMigratedFixture(const std::string& path, int64_t revision, int64_t commit_time_ns,
                           int64_t arm_revision) {
  for (int open = 0; open < 2; ++open) {  // migrates, then opens the migrated file
    SCOPED_TRACE(open == 0 ? "first open (migration)" : "second open");
    auto store = SqliteStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    auto state = (*store)->Load();
    ASSERT_TRUE(state.ok()) << state.status();
    EXPECT_EQ(state->revision, revision);
    EXPECT_EQ(state->commit_time_ns, commit_time_ns);
    ASSERT_EQ(state->frames.size(), 3u);
    const FrameRecord& arm = state->frames[0];  // sorted by name
    EXPECT_EQ(arm.name, "arm");
    EXPECT_EQ(arm.parent, "world");
    EXPECT_EQ(arm.kind, FrameKind::kDynamic);
    EXPECT_EQ(arm.ttl_ns, 5000);
    EXPECT_EQ(arm.history.window_ns, 10000);
    EXPECT_EQ(arm.history.max_samples, 3);
    EXPECT_EQ(arm.authority, "b");
    EXPECT_EQ(arm.modified_revision, arm_revision);
    EXPECT_EQ(arm.last_arrival_ns, 120);
    ASSERT_EQ(arm.samples.size(), 1u);
    EXPECT_EQ(arm.samples[0].stamp_ns, 30);
    // dual (0, 2, 0, 0) = ½ t r with r = 1: t = (4, 0, 0).
    EXPECT_TRUE(arm.samples[0].X_PC.IsApprox(
        RigidTransform::FromRotationTranslation(Quaternion(1, 0, 0, 0), Vector3(4, 0, 0)), 1e-15,
        1e-15));
    EXPECT_EQ(state->frames[1].name, "idle");
    EXPECT_TRUE(state->frames[1].samples.empty());
    EXPECT_EQ(state->frames[2].name, "world");
    ASSERT_EQ(state->frames[2].samples.size(), 1u);
    EXPECT_EQ(state->frames[2].samples[0].stamp_ns, 0);
  }
}

// A file written by schema version 1 (every sample of the history window in a `samples`
// table) is migrated on open: each frame keeps its fields and its newest sample.
TEST(SqliteStore, MigratesSchemaVersion1KeepingEachFramesNewestSample) {
  const std::string path = TempPath("v1.db");
  RemoveStore(path);
  ExecOn(path, absl::StrCat(R"sql(
      CREATE TABLE meta (key TEXT PRIMARY KEY, value INTEGER NOT NULL) WITHOUT ROWID;
      CREATE TABLE frames (name TEXT PRIMARY KEY, parent TEXT NOT NULL, kind INTEGER NOT NULL,
        ttl_ns INTEGER, window_ns INTEGER NOT NULL, max_samples INTEGER NOT NULL,
        authority TEXT NOT NULL, modified_revision INTEGER NOT NULL,
        last_arrival_ns INTEGER NOT NULL) WITHOUT ROWID;
      CREATE TABLE samples (frame TEXT NOT NULL, stamp_ns INTEGER NOT NULL,
        rw REAL NOT NULL, rx REAL NOT NULL, ry REAL NOT NULL, rz REAL NOT NULL,
        dw REAL NOT NULL, dx REAL NOT NULL, dy REAL NOT NULL, dz REAL NOT NULL,
        PRIMARY KEY (frame, stamp_ns)) WITHOUT ROWID;
      INSERT INTO meta VALUES ('revision', 7), ('commit_time_ns', 123);
      INSERT INTO frames VALUES ('world', '', 0, NULL, 10, 1000, 'a', 1, 100),
        ('arm', 'world', 1, 5000, 10000, 3, 'b', 7, 120),
        ('idle', 'world', 1, NULL, 10, 1000, 'c', 2, 101);
      INSERT INTO samples VALUES ('world', 0, 1, 0, 0, 0, 0, 0, 0, 0),
        ('arm', 30, 1, 0, 0, 0, 0, 2, 0, 0),
        ('arm', 10, 1, 0, 0, 0, 0, 0.5, 0, 0),
        ('arm', 20, 1, 0, 0, 0, 0, 1, 0, 0);
      PRAGMA application_id = )sql",
                            SqliteStore::kApplicationId, "; PRAGMA user_version = 1;"));
  ExpectMigratedFixture(path, 7, 123, 7);
  EXPECT_EQ(SqlInt(path, "PRAGMA user_version"), SqliteStore::kSchemaVersion);
  RemoveStore(path);
}

// ------------------------------------------------------------------------------ model test

PutFrame Put(std::string name, std::string parent, FrameKind kind, std::vector<PoseInput> poses) {
  PutFrame put;
  put.name = std::move(name);
  put.parent = std::move(parent);
  put.kind = kind;
  put.poses = std::move(poses);
  return put;
}

WriteBatch Batch(FrameOp op) {
  WriteBatch batch;
  batch.ops.push_back(std::move(op));
  return batch;
}

class Model {
 public:
  explicit Model(uint32_t seed) : rng_(seed) {}

  WriteBatch RandomBatch(const Snapshot& snapshot) {
    WriteBatch batch;
    batch.authority = absl::StrCat("model", Uniform(0, 3));
    const int ops = static_cast<int>(Uniform(1, 4));
    std::vector<std::string> names;
    const absl::StatusOr<std::vector<FrameRecord>> frames = snapshot.ListFrames();
    for (const FrameRecord& r : *frames) names.push_back(r.name);
    for (int i = 0; i < ops; ++i) {
      const int kind = static_cast<int>(Uniform(0, 9));
      const std::string name = absl::StrCat("f", Uniform(0, 11));
      std::string parent;
      if (!names.empty() && Uniform(0, 4) != 0) parent = names[Uniform(0, names.size() - 1)];
      if (parent == name) parent.clear();
      if (kind <= 2) {
        batch.ops.push_back(
            Put(name, parent, FrameKind::kStatic, {PoseInput{std::nullopt, RandomPose()}}));
      } else if (kind <= 6) {
        PutFrame put = Put(name, parent, FrameKind::kDynamic, {});
        const int samples = static_cast<int>(Uniform(0, 4));
        for (int s = 0; s < samples; ++s) {
          // Mostly new stamps, some late, some exact repeats (corrections), some unstamped.
          std::optional<TimeNs> stamp;
          if (Uniform(0, 5) != 0) stamp = clock_ - static_cast<TimeNs>(Uniform(0, 3)) * 1'000'000;
          put.poses.push_back(PoseInput{stamp, RandomPose()});
        }
        if (Uniform(0, 5) == 0) put.history = HistoryLimits{2'000'000, 3};
        if (Uniform(0, 6) == 0) put.ttl_ns = 5'000'000'000;
        batch.ops.push_back(std::move(put));
      } else if (kind == 7 && !names.empty()) {
        MoveFrame move;
        move.name = names[Uniform(0, names.size() - 1)];
        move.delta = RandomPose();
        move.side = Uniform(0, 1) ? MoveFrame::Side::kInParent : MoveFrame::Side::kInFrame;
        batch.ops.push_back(move);
      } else if (!names.empty()) {
        batch.ops.push_back(DeleteFrame{names[Uniform(0, names.size() - 1)], Uniform(0, 1) == 1});
      }
    }
    if (batch.ops.empty()) batch.ops.push_back(Put("root0", "", FrameKind::kStatic, {PoseInput{}}));
    return batch;
  }

  TimeNs Tick() { return clock_ += 1'000'000; }
  TimeNs now() const { return clock_; }

 private:
  uint64_t Uniform(uint64_t lo, uint64_t hi) {
    return std::uniform_int_distribution<uint64_t>(lo, hi)(rng_);
  }
  RigidTransform RandomPose() {
    std::normal_distribution<double> n(0, 1);
    return RigidTransform::FromRotationTranslation(Quaternion(n(rng_), n(rng_), n(rng_), n(rng_)),
                                                   Vector3(n(rng_), n(rng_), n(rng_)));
  }

  std::mt19937 rng_;
  TimeNs clock_ = kT0;
};

// Stored state == the tree's current snapshot: every field of every frame, and its newest
// sample (the store keeps only that one; with `all_samples`, every sample must match, as for
// a tree restored from the store).
void ExpectSameState(const PersistedState& stored, const Snapshot& tree, const std::string& when,
                     bool all_samples = false) {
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
absl::StatusOr<PersistedState> LoadCrashCopy(const std::string& path) {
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

// The fold period under test: 3 groups (a fold every few steps, so that reopening finds the
// last step folded or not, in turn), and the default.
class StoreModel : public testing::TestWithParam<int> {
 protected:
  SqliteStoreOptions Options() const {
    SqliteStoreOptions options;
    if (GetParam() > 0) options.fold_every_groups = GetParam();
    return options;
  }
};

TEST_P(StoreModel, RandomOperationsMatchTheTreeAfterEveryStepAfterCrashesAndAfterReopen) {
  const std::string path = TempPath(absl::StrCat("model-", GetParam(), ".db"));
  RemoveStore(path);
  Model model(424242);
  FrameTreeOptions options;
  options.clock = [&model] { return model.now(); };
  options.default_history = HistoryLimits{4'000'000, 5};
  FrameTree tree(options);
  // Most closes are like a crash between groups (no fold on close); every fourth is clean.
  SqliteStoreOptions store_options = Options();
  store_options.fold_on_close = false;
  auto opened = SqliteStore::Open(path, store_options);
  ASSERT_TRUE(opened.ok()) << opened.status();
  std::unique_ptr<SqliteStore> store = *std::move(opened);
  int committed = 0;
  int folded_steps = 0, logged_steps = 0, reopens = 0;
  int64_t max_log_rows = 0;
  for (int step = 0; step < 400; ++step) {
    // One to three batches per store transaction (group commit), some of them rejected by the
    // tree (cycles, unknown parents, ...), which must leave no trace.
    std::vector<std::shared_ptr<const Snapshot>> group;
    const int batches = 1 + step % 3;
    for (int b = 0; b < batches; ++b) {
      model.Tick();
      auto event = tree.Stage(model.RandomBatch(*tree.staged_snapshot()));
      if (event.ok()) group.push_back(tree.staged_snapshot());
    }
    if (step % 7 == 3) {
      model.Tick();
      auto expired = tree.StageExpiry(model.now() + 6'000'000'000);
      if (expired.ok() && *expired != nullptr) group.push_back(tree.staged_snapshot());
    }
    ASSERT_TRUE(store->Append(group).ok());
    tree.PublishStaged();
    committed += static_cast<int>(group.size());
    auto state = store->Load();
    ASSERT_TRUE(state.ok()) << state.status();
    ExpectSameState(*state, *tree.snapshot(), absl::StrCat("step ", step));
    if (HasFatalFailure()) return;
    // The log holds the groups since the last fold: fewer than the fold period, and none
    // right after a fold.
    const int64_t log_rows = SqlInt(path, "SELECT COUNT(*) FROM log");
    ASSERT_LT(log_rows, store_options.fold_every_groups) << "step " << step;
    if (!group.empty()) (log_rows == 0 ? folded_steps : logged_steps)++;
    max_log_rows = std::max(max_log_rows, log_rows);
    {  // a crash right after this step (the files as they are on disk)
      auto crashed = LoadCrashCopy(path);
      ASSERT_TRUE(crashed.ok()) << crashed.status();
      ExpectSameState(*crashed, *tree.snapshot(),
                      absl::StrCat("after a crash at step ", step, " (", log_rows, " log rows)"));
      if (HasFatalFailure()) return;
    }
    if (step % 23 == 22) {
      const bool clean = store_options.fold_on_close;
      store.reset();
      EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM log"), clean ? 0 : log_rows) << "step " << step;
      store_options.fold_on_close = ++reopens % 4 == 3;  // the next close
      auto reopened = SqliteStore::Open(path, store_options);
      ASSERT_TRUE(reopened.ok()) << reopened.status();
      store = *std::move(reopened);
      auto state2 = store->Load();
      ASSERT_TRUE(state2.ok());
      ExpectSameState(*state2, *tree.snapshot(),
                      absl::StrCat("after ", clean ? "a clean close" : "closing without a fold",
                                   " at step ", step, " (", log_rows, " log rows)"));
      // A tree rebuilt from the store answers like the original.
      auto restored =
          FrameTree::Restore(options, state2->revision, state2->commit_time_ns, state2->frames);
      ASSERT_TRUE(restored.ok()) << restored.status();
      ExpectSameState(*state2, *(*restored)->snapshot(), "restored tree", /*all_samples=*/true);
    }
  }
  EXPECT_GT(committed, 300);
  // Both kinds of step happened.
  EXPECT_GT(logged_steps, 100);
  EXPECT_GT(folded_steps, GetParam() == 3 ? 50 : 1);
  EXPECT_EQ(max_log_rows, store_options.fold_every_groups - 1);
  RemoveStore(path);
}

INSTANTIATE_TEST_SUITE_P(FoldEvery, StoreModel, testing::Values(3, 0),
                         [](const testing::TestParamInfo<int>& info) {
                           return info.param == 0 ? std::string("Default")
                                                  : absl::StrCat(info.param, "Groups");
                         });

TEST(StoreStaging, DiscardedStageLeavesTreeAndStoreAsBefore) {
  const std::string path = TempPath("discard.db");
  RemoveStore(path);
  FrameTree tree;
  auto store = SqliteStore::Open(path);
  ASSERT_TRUE(store.ok());
  ASSERT_TRUE(tree.Stage(Batch(Put("world", "", FrameKind::kStatic, {PoseInput{}}))).ok());
  ASSERT_TRUE((*store)->Append({tree.staged_snapshot()}).ok());
  tree.PublishStaged();
  ASSERT_TRUE(tree.Stage(Batch(Put("a", "world", FrameKind::kStatic, {PoseInput{}}))).ok());
  EXPECT_EQ(tree.revision(), 1);  // staged, not visible
  EXPECT_FALSE(tree.snapshot()->Contains("a"));
  tree.DiscardStaged();  // as after a failed Append
  EXPECT_EQ(tree.staged_snapshot()->revision(), 1);
  auto event = tree.Commit(Batch(Put("b", "world", FrameKind::kStatic, {PoseInput{}})));
  ASSERT_TRUE(event.ok());
  EXPECT_EQ((*event)->revision, 2);
  EXPECT_FALSE(tree.snapshot()->Contains("a"));
  auto state = (*store)->Load();
  ASSERT_TRUE(state.ok());
  EXPECT_EQ(state->revision, 1);
  EXPECT_EQ(state->frames.size(), 1u);
  RemoveStore(path);
}

// A file written by schema version 2 (frames and meta, no log) gets the log table on open and
// keeps every frame; then it takes writes like a new store.
TEST(SqliteStore, MigratesSchemaVersion2KeepingEveryFrame) {
  const std::string path = TempPath("v2.db");
  RemoveStore(path);
  ExecOn(path, absl::StrCat(R"sql(
      CREATE TABLE meta (key TEXT PRIMARY KEY, value INTEGER NOT NULL) WITHOUT ROWID;
      CREATE TABLE frames (name TEXT PRIMARY KEY, parent TEXT NOT NULL, kind INTEGER NOT NULL,
        ttl_ns INTEGER, window_ns INTEGER NOT NULL, max_samples INTEGER NOT NULL,
        authority TEXT NOT NULL, modified_revision INTEGER NOT NULL,
        last_arrival_ns INTEGER NOT NULL, stamp_ns INTEGER,
        rw REAL, rx REAL, ry REAL, rz REAL, dw REAL, dx REAL, dy REAL, dz REAL) WITHOUT ROWID;
      INSERT INTO meta VALUES ('revision', 9), ('commit_time_ns', 456);
      INSERT INTO frames VALUES
        ('world', '', 0, NULL, 10, 1000, 'a', 1, 100, 0, 1, 0, 0, 0, 0, 0, 0, 0),
        ('arm', 'world', 1, 5000, 10000, 3, 'b', 9, 120, 30, 1, 0, 0, 0, 0, 2, 0, 0),
        ('idle', 'world', 1, NULL, 10, 1000, 'c', 2, 101, NULL, NULL, NULL, NULL, NULL, NULL,
         NULL, NULL, NULL);
      PRAGMA application_id = )sql",
                            SqliteStore::kApplicationId, "; PRAGMA user_version = 2;"));
  ExpectMigratedFixture(path, 9, 456, 9);
  EXPECT_EQ(SqlInt(path, "PRAGMA user_version"), SqliteStore::kSchemaVersion);
  EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM sqlite_schema WHERE name = 'log'"), 1);
  // The migrated store takes writes, into its log, and reads them back after a reopen.
  {
    auto store = SqliteStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    auto state = (*store)->Load();
    ASSERT_TRUE(state.ok()) << state.status();
    auto tree = FrameTree::Restore({}, state->revision, state->commit_time_ns, state->frames);
    ASSERT_TRUE(tree.ok()) << tree.status();
    WriteBatch batch;
    batch.ops.push_back(Put("hand", "arm", FrameKind::kStatic, {PoseInput{}}));
    ASSERT_TRUE((*tree)->Stage(std::move(batch)).ok());
    ASSERT_TRUE((*store)->Append({(*tree)->staged_snapshot()}).ok());
    EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM log"), 1);
  }
  auto store = SqliteStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  auto state = (*store)->Load();
  ASSERT_TRUE(state.ok()) << state.status();
  EXPECT_EQ(state->revision, 10);
  EXPECT_EQ(state->frames.size(), 4u);
  RemoveStore(path);
}

// ------------------------------------------------------------------------ the log

// Commits `batch` to the tree and the store as one group.
void CommitTo(FrameTree& tree, SqliteStore& store, WriteBatch batch) {
  ASSERT_TRUE(tree.Stage(std::move(batch)).ok());
  ASSERT_TRUE(store.Append({tree.staged_snapshot()}).ok());
  tree.PublishStaged();
}

// Two revisions, each one group: a static root "world", then a static "arm" under it.
void CommitWorldAndArm(FrameTree& tree, SqliteStore& store) {
  CommitTo(tree, store, Batch(Put("world", "", FrameKind::kStatic, {PoseInput{}})));
  CommitTo(tree, store,
           Batch(Put("arm", "world", FrameKind::kStatic,
                     {PoseInput{std::nullopt, RigidTransform::FromRotationTranslation(
                                                  Quaternion(1, 0, 0, 0), Vector3(1, 2, 3))}})));
}

// Writes a store whose log holds rows (no fold yet), closing it like a crash; returns the
// revision of the log's last row.
int64_t WriteStoreWithLog(const std::string& path) {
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

// The checksum a log row of format 2 ends with (see sqlite_store.cc): zlib's CRC-32 of the
// row's revision and commit time (i64 little-endian each) and the blob's other bytes.
uint32_t RowChecksum(int64_t revision, int64_t commit_time_ns, const std::string& body) {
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
void EditLogRow(const std::string& path, int64_t revision,
                const std::function<std::string(std::string)>& edit, Seal seal = Seal::kAsStored) {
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
void ExpectLoadRefusedLeavingTheFile(const std::string& path, const std::string& what,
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

void ExpectRow2RefusedLeavingTheFile(const std::string& path, const std::string& reason) {
  ExpectLoadRefusedLeavingTheFile(path, "log row of revision 2 is malformed: ", reason);
}

// A row of the frames table (the state as of the last fold) that this store could not have
// written — a value out of range, of the wrong type, or a pose that is not a rigid transform —
// is DATA_LOSS naming the store, the frame and the reason, and the file is left alone. (A
// damaged TTL loaded as it stands would let the next expiry sweep delete a subtree, durably.)
TEST(SqliteStore, MalformedFramesRowIsDataLossNamingItsFrameAndLeavesTheFileAlone) {
  const std::string pristine = TempPath("frames-pristine.db");
  RemoveStore(pristine);
  {
    auto store = SqliteStore::Open(pristine);  // folds on close: both frames go to `frames`
    ASSERT_TRUE(store.ok()) << store.status();
    FrameTree tree;
    CommitWorldAndArm(tree, **store);
  }
  ASSERT_EQ(SqlInt(pristine, "SELECT COUNT(*) FROM frames"), 2);
  ASSERT_EQ(SqlInt(pristine, "SELECT COUNT(*) FROM log"), 0);
  {
    auto store = SqliteStore::Open(pristine);
    ASSERT_TRUE(store.ok()) << store.status();
    auto state = (*store)->Load();
    ASSERT_TRUE(state.ok()) << state.status();  // the unedited file loads
    EXPECT_EQ(state->frames.size(), 2u);
  }
  struct Case {
    std::string set;  // the SET clause applied to frame 'arm'
    std::string reason;
  };
  const std::vector<Case> cases = {
      {"kind = 2", "unknown kind 2"},
      {"kind = 'static'", "kind is not an integer"},
      {"ttl_ns = -1", "has a negative ttl_ns -1"},
      {"ttl_ns = 1.5", "ttl_ns is neither an integer nor NULL"},
      {"window_ns = -5", "has a negative history window_ns -5"},
      {"max_samples = -1", "has a negative history max_samples -1"},
      {"max_samples = 1099511627776", "history max_samples 1099511627776 is out of range"},
      {"parent = x'776f726c64'", "parent is not text"},
      {"authority = x'00'", "authority is not text"},
      {"last_arrival_ns = 'soon'", "last_arrival_ns is not an integer"},
      {"rx = NULL", "pose component 2 of 8 is not a real number"},
      {"rw = 2.0", "its pose is not a rigid transform"},
      {"stamp_ns = NULL", "is static and has no pose"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.set);
    const std::string path = TempPath("frames-bad.db");
    RemoveStore(path);
    std::filesystem::copy_file(pristine, path);
    ExecOn(path, absl::StrCat("UPDATE frames SET ", c.set, " WHERE name = 'arm'"));
    ExpectLoadRefusedLeavingTheFile(path, "frames row of frame 'arm' is malformed: ", c.reason);
    RemoveStore(path);
  }
  RemoveStore(pristine);
}

// A malformed log row: Load fails with DATA_LOSS naming the store, the row's revision and the
// reason, and the file is left byte for byte as it was (nothing folds it away).
TEST(SqliteLog, MalformedRowIsDataLossNamingItsRevisionAndLeavesTheFileAlone) {
  const std::string path = TempPath("badlog.db");
  struct Case {
    std::string name;
    std::function<std::string(std::string)> edit;
    std::string reason;
    Seal seal = Seal::kReseal;
  };
  // The last row's blob without its checksum (resealed after the edit, unless kAsStored):
  // format byte, count, one static frame image: tag, name "arm", parent "world", kind, flags,
  // window_ns (bytes 24..31), max_samples (32..35), authority, revisions, stamp, 8 doubles.
  auto set_top_bit = [](size_t byte) {
    return [byte](std::string b) {
      b[byte] = static_cast<char>(b[byte] | 0x80);
      return b;
    };
  };
  const std::vector<Case> cases = {
      {"bad format byte",
       [](std::string b) {
         b[0] = 7;
         return b;
       },
       "unknown image format 7 (this server reads format 2)"},
      {"format 1 (no checksum)",
       [](std::string b) {
         b[0] = 1;
         return b;
       },
       "unknown image format 1 (this server reads format 2)"},
      {"a byte changed, checksum as stored",
       [](std::string b) {
         b[10] = static_cast<char>(b[10] ^ 0x01);
         return b;
       },
       "checksum mismatch", Seal::kAsStored},
      {"checksum changed",
       [](std::string b) {
         b.back() = static_cast<char>(b.back() ^ 0x40);
         return b;
       },
       "checksum mismatch", Seal::kAsStored},
      {"truncated", [](std::string b) { return b.substr(0, b.size() - 3); }, "truncated"},
      {"empty", [](std::string) { return std::string(); }, "truncated in the format byte",
       Seal::kAsStored},
      {"no room for a checksum", [](std::string b) { return b.substr(0, 6); },
       "truncated in the image count or the checksum", Seal::kAsStored},
      {"trailing bytes", [](std::string b) { return b + "xy"; }, "2 bytes after the last"},
      {"bad pose",
       [](std::string b) {
         // The real part (first 4 of the 8 doubles) all zero: not a unit quaternion.
         std::fill(b.end() - 64, b.end() - 32, '\0');
         return b;
       },
       "the pose of image 0 (frame 'arm') is not a rigid transform"},
      {"unknown tag",
       [](std::string b) {
         b[5] = 9;
         return b;
       },
       "unknown tag 9"},
      {"negative window_ns", set_top_bit(31),
       "image 0 (frame 'arm') has a negative history window_ns -"},
      {"negative max_samples", set_top_bit(35),
       "image 0 (frame 'arm') has a negative history max_samples -"},
      {"negative ttl_ns",
       [](std::string b) {
         // The has-ttl flag, and a ttl_ns with its top bit set before window_ns.
         std::string out = b.substr(0, 23);
         out.push_back(static_cast<char>(b.at(23) | 1));
         out.append("\0\0\0\0\0\0\0\x80", 8);
         out.append(b, 24);
         return out;
       },
       "image 0 (frame 'arm') has a negative ttl_ns -9223372036854775808"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const int64_t revision = WriteStoreWithLog(path);
    ASSERT_EQ(revision, 2);
    EditLogRow(path, revision, c.edit, c.seal);
    ASSERT_FALSE(std::filesystem::exists(path + "-wal"));
    ExpectRow2RefusedLeavingTheFile(path, c.reason);
    EXPECT_TRUE(!std::filesystem::exists(path + "-wal") ||
                std::filesystem::file_size(path + "-wal") == 0);
  }
  // The checksum covers the row's revision and commit time: a blob moved to another row, or a
  // commit time changed, does not load.
  for (const char* edit : {"UPDATE log SET commit_time_ns = commit_time_ns + 1 WHERE revision = 2",
                           "UPDATE log SET images = (SELECT images FROM log WHERE revision = 2) "
                           "WHERE revision = 1"}) {
    SCOPED_TRACE(edit);
    WriteStoreWithLog(path);
    ASSERT_EQ(SqlInt(path, edit), 0);
    auto store = SqliteStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    auto state = (*store)->Load();
    ASSERT_EQ(state.status().code(), absl::StatusCode::kDataLoss) << state.status();
    EXPECT_NE(state.status().message().find("is malformed: checksum mismatch"), std::string::npos)
        << state.status();
  }
  // A row that is not after the folded revision (the log and meta disagree).
  WriteStoreWithLog(path);
  ASSERT_EQ(SqlInt(path, "UPDATE meta SET value = 5 WHERE key = 'revision'"), 0);
  auto store = SqliteStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  auto state = (*store)->Load();
  ASSERT_EQ(state.status().code(), absl::StatusCode::kDataLoss) << state.status();
  EXPECT_NE(state.status().message().find("revision 1 is malformed: its revision is not after 5"),
            std::string::npos)
      << state.status();
  store->reset();
  RemoveStore(path);
}

// Any damage to a log row (each byte inverted in turn, each truncation) fails with DATA_LOSS
// naming the store and the row: the format byte as an unknown format, a truncation below the
// 9 bytes of format, count and checksum as truncated, every other damage as a checksum
// mismatch. The file is left as it was; never a crash (this test runs under the sanitizers
// too).
TEST(SqliteLog, EveryDamagedByteIsDataLoss) {
  const std::string path = TempPath("damage.db");
  ASSERT_EQ(WriteStoreWithLog(path), 2);
  const std::string original = ReadBytes(path);
  const size_t size =
      static_cast<size_t>(SqlInt(path, "SELECT LENGTH(images) FROM log WHERE revision = 2"));
  ASSERT_GT(size, 64u);
  for (size_t i = 0; i < 2 * size; ++i) {
    const bool inverted = i < size;
    const size_t length = i - size;  // when truncated
    SCOPED_TRACE(inverted ? absl::StrCat("byte ", i, " inverted")
                          : absl::StrCat("truncated to ", length, " bytes"));
    {
      std::ofstream out(path, std::ios::binary | std::ios::trunc);
      out << original;
    }
    EditLogRow(path, 2, [&](std::string b) {
      if (inverted) {
        b[i] = static_cast<char>(~b[i]);
      } else {
        b.resize(length);
      }
      return b;
    });
    ASSERT_FALSE(std::filesystem::exists(path + "-wal"));
    ExpectRow2RefusedLeavingTheFile(path, inverted && i == 0 ? "unknown image format 253"
                                          : !inverted && length == 0
                                              ? "truncated in the format byte"
                                          : !inverted && length < 9 ? "truncated in the image count"
                                                                    : "checksum mismatch");
  }
  RemoveStore(path);
}

// Deletes, TTL expiry and a frame deleted and re-created within one fold window: the log's
// tombstones and images replay onto the folded frames in order.
TEST(SqliteLog, DeletesExpiryAndRecreationReplayInOrder) {
  const std::string path = TempPath("replay.db");
  RemoveStore(path);
  TimeNs now = kT0;
  FrameTreeOptions tree_options;
  tree_options.clock = [&now] { return now; };
  FrameTree tree(tree_options);
  SqliteStoreOptions options;
  options.fold_every_groups = 4;  // folds at the 4th group, then logs again
  options.fold_on_close = false;
  auto opened = SqliteStore::Open(path, options);
  ASSERT_TRUE(opened.ok()) << opened.status();
  std::unique_ptr<SqliteStore> store = *std::move(opened);
  auto expect_reopened_equal = [&](const std::string& when, int64_t log_rows) {
    SCOPED_TRACE(when);
    EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM log"), log_rows);
    store.reset();  // as a crash: no fold
    auto reopened = SqliteStore::Open(path, options);
    ASSERT_TRUE(reopened.ok()) << reopened.status();
    store = *std::move(reopened);
    auto state = store->Load();
    ASSERT_TRUE(state.ok()) << state.status();
    ExpectSameState(*state, *tree.snapshot(), when);
  };
  auto pose = [](double x) {
    return RigidTransform::FromRotationTranslation(Quaternion(1, 0, 0, 0), Vector3(x, 0, 0));
  };
  // Group 1..3 in the log; group 4 folds.
  CommitTo(tree, *store, Batch(Put("world", "", FrameKind::kStatic, {PoseInput{}})));
  PutFrame sensor = Put("sensor", "world", FrameKind::kDynamic, {PoseInput{now, pose(1)}});
  sensor.ttl_ns = 1'000'000'000;
  CommitTo(tree, *store, Batch(sensor));
  CommitTo(tree, *store, Batch(Put("x", "world", FrameKind::kStatic, {PoseInput{{}, pose(2)}})));
  expect_reopened_equal("three groups, none folded", 3);
  ASSERT_TRUE(store->Append({}).ok());  // nothing: no group
  CommitTo(tree, *store, Batch(Put("y", "x", FrameKind::kStatic, {PoseInput{{}, pose(3)}})));
  expect_reopened_equal("folded at the fourth group", 0);
  EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM frames"), 4);
  // In the log: x deleted with its child y, then x re-created as a dynamic frame, then
  // sensor's time-to-live runs out.
  CommitTo(tree, *store, Batch(DeleteFrame{"x", /*recursive=*/true}));
  ASSERT_FALSE(tree.snapshot()->Contains("y"));
  CommitTo(tree, *store,
           Batch(Put("x", "world", FrameKind::kDynamic, {PoseInput{now + 5, pose(4)}})));
  expect_reopened_equal("x deleted and re-created within the window", 2);
  ASSERT_EQ(tree.snapshot()->GetFrame("x")->kind, FrameKind::kDynamic);
  now += 2'000'000'000;
  auto expired = tree.StageExpiry(now);
  ASSERT_TRUE(expired.ok()) << expired.status();
  ASSERT_NE(*expired, nullptr);
  ASSERT_TRUE(store->Append({tree.staged_snapshot()}).ok());
  tree.PublishStaged();
  ASSERT_FALSE(tree.snapshot()->Contains("sensor"));
  expect_reopened_equal("sensor expired", 3);
  // A frame created and deleted within the window never reaches `frames`.
  CommitTo(tree, *store, Batch(Put("brief", "world", FrameKind::kStatic, {PoseInput{}})));
  expect_reopened_equal("brief created: folded", 0);
  CommitTo(tree, *store, Batch(Put("brief2", "world", FrameKind::kStatic, {PoseInput{}})));
  CommitTo(tree, *store, Batch(DeleteFrame{"brief2", false}));
  expect_reopened_equal("brief2 created and deleted", 2);
  EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM frames WHERE name = 'brief2'"), 0);
  store.reset();
  RemoveStore(path);
}

// The byte bound folds too, counting the group's own images: with a bound of one byte every
// group (larger than the bound) folds directly and no log row is written; with a bound that
// holds one of these groups' rows but not two, every other group folds.
TEST(SqliteLog, LogBytesBoundFoldsCountingTheGroupsOwnImages) {
  const std::string path = TempPath("bytes.db");
  for (const size_t bound : {size_t{1}, size_t{200}}) {
    SCOPED_TRACE(absl::StrCat("bound ", bound, " bytes"));
    RemoveStore(path);
    SqliteStoreOptions options;
    options.fold_every_groups = 1000;
    options.fold_max_log_bytes = bound;
    options.fold_on_close = false;
    FrameTree tree;
    std::vector<int64_t> log_rows;
    {
      auto store = SqliteStore::Open(path, options);
      ASSERT_TRUE(store.ok()) << store.status();
      CommitTo(tree, **store, Batch(Put("world", "", FrameKind::kStatic, {PoseInput{}})));
      log_rows.push_back(SqlInt(path, "SELECT COUNT(*) FROM log"));
      for (int i = 0; i < 4; ++i) {
        CommitTo(tree, **store,
                 Batch(Put(absl::StrCat("f", i), "world", FrameKind::kStatic, {PoseInput{}})));
        log_rows.push_back(SqlInt(path, "SELECT COUNT(*) FROM log"));
        if (bound == 200 && log_rows.back() == 1) {
          // One row fits the bound, two do not.
          const int64_t row = SqlInt(path, "SELECT LENGTH(images) FROM log");
          ASSERT_LE(row, 200);
          ASSERT_GT(row, 100);
        }
      }
    }
    const std::vector<int64_t> expected =
        bound == 1 ? std::vector<int64_t>{0, 0, 0, 0, 0} : std::vector<int64_t>{1, 0, 1, 0, 1};
    EXPECT_EQ(log_rows, expected);
    EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM frames"), bound == 1 ? 5 : 4);
    EXPECT_EQ(SqlInt(path, "SELECT value FROM meta WHERE key = 'revision'"), bound == 1 ? 5 : 4);
    auto store = SqliteStore::Open(path, options);
    ASSERT_TRUE(store.ok()) << store.status();
    auto state = (*store)->Load();
    ASSERT_TRUE(state.ok()) << state.status();
    ExpectSameState(*state, *tree.snapshot(), "after reopen");
  }
  RemoveStore(path);
}

// ------------------------------------------------------------- injected failures

struct InjectedFailure {
  std::string name;
  // The body of CREATE TRIGGER injected ...: which statement fails.
  std::string trigger;
  // Groups committed before the failing one (fold period 4: 3 makes the failing group a fold).
  int groups_before;
};

// Test names show the case's name, not its bytes.
void PrintTo(const InjectedFailure& failure, std::ostream* os) { *os << failure.name; }

class SqliteInjectedFailure : public testing::TestWithParam<InjectedFailure> {};

// A statement of Append fails (a trigger raises): Append returns UNAVAILABLE, nothing of the
// group is stored (a restart finds the state of the last successful Append, log and all), and
// once the trigger is gone the same group and the next ones commit and fold.
TEST_P(SqliteInjectedFailure, AppendFailsUnavailableAndLeavesTheLastCommittedState) {
  const InjectedFailure& failure = GetParam();
  const std::string path = TempPath(absl::StrCat("inject-", failure.name, ".db"));
  RemoveStore(path);
  SqliteStoreOptions options;
  options.fold_every_groups = 4;
  options.fold_on_close = false;
  auto opened = SqliteStore::Open(path, options);
  ASSERT_TRUE(opened.ok()) << opened.status();
  std::unique_ptr<SqliteStore> store = *std::move(opened);
  FrameTree tree;
  auto pose = [](double x) {
    return RigidTransform::FromRotationTranslation(Quaternion(1, 0, 0, 0), Vector3(x, 0, 0));
  };
  CommitTo(tree, *store, Batch(Put("world", "", FrameKind::kStatic, {PoseInput{}})));
  const std::vector<std::string> names = {"a", "b", "d", "e", "f", "g"};
  for (int i = 1; i < failure.groups_before; ++i) {
    CommitTo(tree, *store,
             Batch(Put(names[i - 1], "world", FrameKind::kStatic, {PoseInput{{}, pose(i)}})));
  }
  ASSERT_EQ(SqlInt(path, "SELECT COUNT(*) FROM log"), failure.groups_before);
  const int64_t committed = tree.revision();

  ExecOn(path, absl::StrCat("CREATE TRIGGER injected ", failure.trigger));
  // The failing group: a new frame "c" and a new pose for "a" (a fold writes a, b, c, world in
  // this order).
  auto group = [&] {
    WriteBatch batch;
    batch.ops.push_back(Put("c", "world", FrameKind::kStatic, {PoseInput{{}, pose(7)}}));
    batch.ops.push_back(Put("a", "world", FrameKind::kStatic, {PoseInput{{}, pose(8)}}));
    return batch;
  };
  ASSERT_TRUE(tree.Stage(group()).ok());
  absl::Status status = store->Append({tree.staged_snapshot()});
  tree.DiscardStaged();
  ASSERT_EQ(status.code(), absl::StatusCode::kUnavailable) << status;
  EXPECT_NE(status.message().find(path), std::string::npos) << status;
  EXPECT_NE(status.message().find("injected"), std::string::npos) << status;
  EXPECT_EQ(tree.revision(), committed);
  EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM log"), failure.groups_before);
  EXPECT_EQ(SqlInt(path, "SELECT value FROM meta WHERE key = 'revision'"), 0);
  {
    auto crashed = LoadCrashCopy(path);
    ASSERT_TRUE(crashed.ok()) << crashed.status();
    ExpectSameState(*crashed, *tree.snapshot(), "after the failed Append");
  }
  // The same connection fails again while the trigger is there.
  ASSERT_TRUE(tree.Stage(group()).ok());
  EXPECT_EQ(store->Append({tree.staged_snapshot()}).code(), absl::StatusCode::kUnavailable);
  tree.DiscardStaged();

  ExecOn(path, "DROP TRIGGER injected");
  CommitTo(tree, *store, group());
  if (HasFatalFailure()) return;
  EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM log"),
            failure.groups_before == 3 ? 0 : failure.groups_before + 1);
  {
    auto crashed = LoadCrashCopy(path);
    ASSERT_TRUE(crashed.ok()) << crashed.status();
    ExpectSameState(*crashed, *tree.snapshot(), "after the trigger was dropped");
  }
  // More groups: at least one more fold.
  for (int i = 0; i < 5; ++i) {
    CommitTo(tree, *store, Batch(Put("c", "world", FrameKind::kStatic, {PoseInput{{}, pose(i)}})));
  }
  EXPECT_GT(SqlInt(path, "SELECT value FROM meta WHERE key = 'revision'"), committed + 1);
  store.reset();
  auto reopened = SqliteStore::Open(path, options);
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  auto state = (*reopened)->Load();
  ASSERT_TRUE(state.ok()) << state.status();
  ExpectSameState(*state, *tree.snapshot(), "reopened after the writes resumed");
  reopened->reset();
  RemoveStore(path);
}

INSTANTIATE_TEST_SUITE_P(
    Trigger, SqliteInjectedFailure,
    testing::Values(
        // The fold's DELETE FROM log.
        InjectedFailure{"DeleteLogInFold",
                        "BEFORE DELETE ON log BEGIN SELECT RAISE(FAIL, 'injected'); END", 3},
        // The fold's upsert of "b", after "a" was written.
        InjectedFailure{"InsertFrameMidFold",
                        "BEFORE INSERT ON frames WHEN NEW.name = 'b' BEGIN "
                        "SELECT RAISE(FAIL, 'injected'); END",
                        3},
        // The log row of a group that does not fold.
        InjectedFailure{"InsertLog",
                        "BEFORE INSERT ON log BEGIN SELECT RAISE(FAIL, 'injected'); END", 2},
        // The fold's update of meta (after frames and the log were written).
        InjectedFailure{"UpdateMetaInFold",
                        "BEFORE UPDATE ON meta BEGIN SELECT RAISE(FAIL, 'injected'); END", 3}),
    [](const testing::TestParamInfo<InjectedFailure>& info) { return info.param.name; });

// A close-time fold that fails (the log cannot be cleared) is rolled back: the log stays as
// it was and the next start replays it; a later clean close folds.
TEST(SqliteCloseFold, FailedCloseTimeFoldLeavesTheLogAndItReplays) {
  const std::string path = TempPath("inject-close.db");
  RemoveStore(path);
  FrameTree tree;
  {
    auto store = SqliteStore::Open(path);  // folds on close
    ASSERT_TRUE(store.ok()) << store.status();
    CommitTo(tree, **store, Batch(Put("world", "", FrameKind::kStatic, {PoseInput{}})));
    CommitTo(tree, **store, Batch(Put("a", "world", FrameKind::kStatic, {PoseInput{}})));
    ASSERT_EQ(SqlInt(path, "SELECT COUNT(*) FROM log"), 2);
    ExecOn(path,
           "CREATE TRIGGER injected BEFORE DELETE ON log BEGIN "
           "SELECT RAISE(FAIL, 'injected'); END");
    const absl::Status closed = (*store)->Close();  // the fold fails
    EXPECT_EQ(closed.code(), absl::StatusCode::kUnavailable) << closed;
    EXPECT_NE(closed.message().find("folding the log on close (left for the next start to "
                                    "replay): store '" +
                                    path + "': clearing the log: injected"),
              std::string::npos)
        << closed;
    EXPECT_EQ((*store)->Append({tree.snapshot()}).code(), absl::StatusCode::kFailedPrecondition);
    EXPECT_TRUE((*store)->Close().ok());  // closed already
  }
  EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM log"), 2);
  EXPECT_EQ(SqlInt(path, "SELECT value FROM meta WHERE key = 'revision'"), 0);
  EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM frames"), 0);
  ExecOn(path, "DROP TRIGGER injected");
  {
    auto store = SqliteStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    auto state = (*store)->Load();
    ASSERT_TRUE(state.ok()) << state.status();
    ExpectSameState(*state, *tree.snapshot(), "replayed after the failed close-time fold");
  }
  // A connection that only loaded does not fold on close (it has no snapshot to fold from):
  // the log replays again.
  EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM log"), 2);
  {
    auto store = SqliteStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    auto state = (*store)->Load();
    ASSERT_TRUE(state.ok()) << state.status();
    ExpectSameState(*state, *tree.snapshot(), "replayed again");
    CommitTo(tree, **store, Batch(Put("b", "world", FrameKind::kStatic, {PoseInput{}})));
    EXPECT_TRUE((*store)->Close().ok());  // this close folds
  }
  EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM log"), 0);
  EXPECT_EQ(SqlInt(path, "SELECT value FROM meta WHERE key = 'revision'"), tree.revision());
  auto store = SqliteStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  auto state = (*store)->Load();
  ASSERT_TRUE(state.ok()) << state.status();
  ExpectSameState(*state, *tree.snapshot(), "after the clean close");
  store->reset();
  RemoveStore(path);
}

// A version-3 file without one of its tables is refused on open, naming the table; the file
// is left as it was.
TEST(SqliteStore, RefusesASchemaVersion3FileMissingATable) {
  const std::string path = TempPath("missing-table.db");
  for (const char* table : {"log", "frames", "meta"}) {
    SCOPED_TRACE(table);
    RemoveStore(path);
    {
      auto store = SqliteStore::Open(path);
      ASSERT_TRUE(store.ok()) << store.status();
    }
    ExecOn(path, absl::StrCat("DROP TABLE ", table));
    ASSERT_FALSE(std::filesystem::exists(path + "-wal"));
    const std::string before = ReadBytes(path);
    auto store = SqliteStore::Open(path);
    ASSERT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
    const std::string message(store.status().message());
    EXPECT_NE(message.find(absl::StrCat("store '", path, "' is not usable: its table '", table,
                                        "' is missing (schema version 3 has the tables frames, "
                                        "meta and log)")),
              std::string::npos)
        << message;
    EXPECT_NE(message.find("frametree will not modify it"), std::string::npos) << message;
    EXPECT_EQ(ReadBytes(path), before);
  }
  RemoveStore(path);
}

}  // namespace
}  // namespace frametree::store
