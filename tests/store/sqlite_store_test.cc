// The SQLite store: schema checks and migrations on open, malformed rows of the frames table,
// and a discarded stage leaving tree and store as before.
#include "store/sqlite_store.h"

#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "tests/store/sqlite_test_util.h"

namespace frametree::store {
namespace {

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
