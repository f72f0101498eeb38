// The SQLite store's fold in steps (a fold with more pending frames than a group may write
// proceeds over the next groups) and the load of a large store with a log to merge.
#include <algorithm>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "store/sqlite_store.h"
#include "tests/store/sqlite_test_util.h"

namespace frametree::store {
namespace {

RigidTransform At(double x) {
  return RigidTransform::FromRotationTranslation(Quaternion(1, 0, 0, 0), Vector3(x, 0, 0));
}

// One batch of `count` static frames under world, named prefix0, prefix1, ...
WriteBatch Many(const std::string& prefix, int count, double x) {
  WriteBatch batch;
  for (int i = 0; i < count; ++i) {
    batch.ops.push_back(
        Put(absl::StrCat(prefix, i), "world", FrameKind::kStatic, {PoseInput{{}, At(x)}}));
  }
  return batch;
}

int64_t LogRows(const std::string& path) { return SqlInt(path, "SELECT COUNT(*) FROM log"); }
int64_t FrameRows(const std::string& path) { return SqlInt(path, "SELECT COUNT(*) FROM frames"); }
int64_t FoldRevision(const std::string& path) {
  return SqlInt(path, "SELECT value FROM meta WHERE key = 'revision'");
}

// After a bulk load, the fold that starts writes a bounded step per group (fold_step_frames
// and twice the group's frames), never the whole load in one group; a crash after any step
// recovers exactly the acknowledged state, also for frames a step wrote and a later group
// changed or deleted; the group that can write every pending frame completes the fold.
TEST(SqliteFoldSteps, BulkLoadFoldsInBoundedStepsAndEveryStepRecovers) {
  const std::string path = TempPath("fold-steps.db");
  RemoveStore(path);
  SqliteStoreOptions options;
  options.fold_every_groups = 3;
  options.fold_step_frames = 10;
  options.fold_on_close = false;
  auto opened = SqliteStore::Open(path, options);
  ASSERT_TRUE(opened.ok()) << opened.status();
  std::unique_ptr<SqliteStore> store = *std::move(opened);
  FrameTree tree;
  CommitTo(tree, *store, Batch(Put("world", "", FrameKind::kStatic, {PoseInput{}})));
  CommitTo(tree, *store, Many("bulk", 200, 1));  // the bulk load: in the log
  ASSERT_EQ(LogRows(path), 2);
  ASSERT_EQ(FrameRows(path), 0);
  // The third group starts the fold: it writes 10 + 2 of the 202 pending frames.
  int groups = 0;
  int64_t rows_before = FrameRows(path);
  while (LogRows(path) != 0) {
    ASSERT_LT(groups, 40) << "the fold does not complete";
    // One frame per group; some groups change or delete a frame an earlier step wrote
    // (bulk0, bulk1, ... are written first: key order).
    WriteBatch batch;
    if (groups == 4) {
      batch = Batch(DeleteFrame{"bulk1", false});
    } else if (groups == 6) {
      batch = Batch(Put("bulk2", "world", FrameKind::kStatic, {PoseInput{{}, At(9)}}));
    } else {
      batch = Batch(Put("writer", "world", FrameKind::kStatic, {PoseInput{{}, At(groups)}}));
    }
    CommitTo(tree, *store, std::move(batch));
    if (HasFatalFailure()) return;
    ++groups;
    const int64_t rows = FrameRows(path);
    if (LogRows(path) != 0) {
      // A step: at most 10 + 2 rows more, and the fold revision stays.
      EXPECT_LE(rows - rows_before, 12) << "group " << groups;
      EXPECT_GE(rows, rows_before - 1) << "group " << groups;
      EXPECT_EQ(FoldRevision(path), 0) << "group " << groups;
      EXPECT_EQ(LogRows(path), 2 + groups) << "group " << groups;
    }
    rows_before = rows;
    auto crashed = LoadCrashCopy(path);
    ASSERT_TRUE(crashed.ok()) << crashed.status();
    ExpectSameState(*crashed, *tree.snapshot(), absl::StrCat("crash after group ", groups));
    if (HasFatalFailure()) return;
  }
  // 202 frames pending and about 11 written per step: the fold took many groups, not one.
  EXPECT_GE(groups, 15);
  EXPECT_LE(groups, 22);
  EXPECT_EQ(FoldRevision(path), tree.revision());
  EXPECT_EQ(FrameRows(path), tree.snapshot()->frame_count());
  EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM frames WHERE name = 'bulk1'"), 0);
  // A reopened store (Load) and one that only appends (its first Append reads the log) go on.
  store.reset();
  auto reopened = SqliteStore::Open(path, options);
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  auto state = (*reopened)->Load();
  ASSERT_TRUE(state.ok()) << state.status();
  ExpectSameState(*state, *tree.snapshot(), "reopened after the fold");
  reopened->reset();
  RemoveStore(path);
}

// A store closed (or killed) in the middle of a fold: the next connection counts every frame
// the log touched as pending, since it cannot know which a step already wrote, and finishes
// the fold in steps from there; a clean close in the middle of a fold folds everything.
TEST(SqliteFoldSteps, FoldInterruptedByARestartContinuesAndCloseFinishesIt) {
  const std::string path = TempPath("fold-restart.db");
  RemoveStore(path);
  SqliteStoreOptions options;
  options.fold_every_groups = 2;
  options.fold_step_frames = 10;
  options.fold_on_close = false;
  FrameTree tree;
  {
    auto store = SqliteStore::Open(path, options);
    ASSERT_TRUE(store.ok()) << store.status();
    WriteBatch bulk = Many("a", 100, 1);
    bulk.ops.insert(bulk.ops.begin(), Put("world", "", FrameKind::kStatic, {PoseInput{}}));
    CommitTo(tree, **store, std::move(bulk));  // in the log
    CommitTo(tree, **store, Many("b", 5, 2));  // starts the fold: a step of 10 + 2 * 5
    ASSERT_EQ(LogRows(path), 2);
    ASSERT_EQ(FrameRows(path), 20);
  }  // as a crash
  {
    // Append without Load: the first Append reads the log (all 106 frames pending again).
    auto store = SqliteStore::Open(path, options);
    ASSERT_TRUE(store.ok()) << store.status();
    CommitTo(tree, **store, Batch(Put("c", "world", FrameKind::kStatic, {PoseInput{}})));
    EXPECT_EQ(LogRows(path), 3);
    auto crashed = LoadCrashCopy(path);
    ASSERT_TRUE(crashed.ok()) << crashed.status();
    ExpectSameState(*crashed, *tree.snapshot(), "a step after the restart");
  }
  options.fold_on_close = true;
  {
    auto store = SqliteStore::Open(path, options);
    ASSERT_TRUE(store.ok()) << store.status();
    auto state = (*store)->Load();
    ASSERT_TRUE(state.ok()) << state.status();
    ExpectSameState(*state, *tree.snapshot(), "loaded in the middle of a fold");
    CommitTo(tree, **store, Batch(Put("d", "world", FrameKind::kStatic, {PoseInput{}})));
    EXPECT_EQ(LogRows(path), 4);
    EXPECT_TRUE((*store)->Close().ok());  // folds what is left
  }
  EXPECT_EQ(LogRows(path), 0);
  EXPECT_EQ(FoldRevision(path), tree.revision());
  EXPECT_EQ(FrameRows(path), tree.snapshot()->frame_count());
  auto crashed = LoadCrashCopy(path);
  ASSERT_TRUE(crashed.ok()) << crashed.status();
  ExpectSameState(*crashed, *tree.snapshot(), "after the close-time fold");
  RemoveStore(path);
}

// A step that fails (a trigger refuses one of its upserts) stores nothing of the group and
// leaves the fold where it was: the group commits once the trigger is gone and the fold goes on
// to the end.
TEST(SqliteFoldSteps, FailedStepLeavesTheFoldWhereItWas) {
  const std::string path = TempPath("fold-inject.db");
  RemoveStore(path);
  SqliteStoreOptions options;
  options.fold_every_groups = 2;
  options.fold_step_frames = 5;
  options.fold_on_close = false;
  auto opened = SqliteStore::Open(path, options);
  ASSERT_TRUE(opened.ok()) << opened.status();
  std::unique_ptr<SqliteStore> store = *std::move(opened);
  FrameTree tree;
  WriteBatch bulk = Many("f", 30, 1);
  bulk.ops.insert(bulk.ops.begin(), Put("world", "", FrameKind::kStatic, {PoseInput{}}));
  CommitTo(tree, *store, std::move(bulk));
  // The first step (5 + 2 frames, key order): f0 f1 f10 f11 f12 f13 f14.
  CommitTo(tree, *store, Batch(Put("x", "world", FrameKind::kStatic, {PoseInput{}})));
  ASSERT_EQ(LogRows(path), 2);
  const int64_t rows = FrameRows(path);
  ASSERT_EQ(rows, 7);
  // The next step would write f15 ... f19 f2 f20: the upsert of f2 fails.
  ExecOn(path,
         "CREATE TRIGGER injected BEFORE INSERT ON frames WHEN NEW.name = 'f2' BEGIN SELECT "
         "RAISE(FAIL, 'injected'); END");
  ASSERT_TRUE(tree.Stage(Batch(Put("x", "world", FrameKind::kStatic, {PoseInput{}}))).ok());
  const absl::Status status = store->Append({tree.staged_snapshot()});
  tree.DiscardStaged();
  ASSERT_EQ(status.code(), absl::StatusCode::kUnavailable) << status;
  EXPECT_EQ(LogRows(path), 2);
  EXPECT_EQ(FrameRows(path), rows);
  {
    auto crashed = LoadCrashCopy(path);
    ASSERT_TRUE(crashed.ok()) << crashed.status();
    ExpectSameState(*crashed, *tree.snapshot(), "after the failed step");
  }
  ExecOn(path, "DROP TRIGGER injected");
  for (int i = 0; i < 12 && LogRows(path) != 0; ++i) {
    CommitTo(tree, *store, Batch(Put("x", "world", FrameKind::kStatic, {PoseInput{{}, At(i)}})));
    auto crashed = LoadCrashCopy(path);
    ASSERT_TRUE(crashed.ok()) << crashed.status();
    ExpectSameState(*crashed, *tree.snapshot(), absl::StrCat("step ", i));
  }
  EXPECT_EQ(LogRows(path), 0);
  EXPECT_EQ(SqlInt(path, "SELECT COUNT(*) FROM frames WHERE name = 'f2'"), 1);
  EXPECT_EQ(FrameRows(path), tree.snapshot()->frame_count());
  EXPECT_EQ(FoldRevision(path), tree.revision());
  store.reset();
  RemoveStore(path);
}

// A large folded store with a log that changes, deletes and adds frames before the first name,
// after the last and in between, and deletes a frame the log itself added: Load returns every
// frame once, in name order, as the tree has them.
TEST(SqliteBulkLoad, LargeStoreWithALogLoadsInNameOrder) {
  const std::string path = TempPath("bulk-load.db");
  RemoveStore(path);
  SqliteStoreOptions options;
  options.fold_every_groups = 2;
  options.fold_on_close = false;
  FrameTree tree;
  {
    auto store = SqliteStore::Open(path, options);
    ASSERT_TRUE(store.ok()) << store.status();
    CommitTo(tree, **store, Batch(Put("world", "", FrameKind::kStatic, {PoseInput{}})));
    CommitTo(tree, **store, Many("m", 20000, 1));  // folds: the frames table
    ASSERT_EQ(LogRows(path), 0);
    options.fold_every_groups = 1000;
  }
  {
    auto store = SqliteStore::Open(path, options);
    ASSERT_TRUE(store.ok()) << store.status();
    WriteBatch batch;
    batch.ops.push_back(Put("a_first", "world", FrameKind::kStatic, {PoseInput{}}));
    batch.ops.push_back(Put("z_last", "world", FrameKind::kStatic, {PoseInput{}}));
    batch.ops.push_back(Put("m5000_new", "m5000", FrameKind::kStatic, {PoseInput{}}));
    batch.ops.push_back(Put("m7", "world", FrameKind::kStatic, {PoseInput{{}, At(7)}}));
    batch.ops.push_back(DeleteFrame{"m19999", false});
    batch.ops.push_back(DeleteFrame{"m0", false});
    CommitTo(tree, **store, std::move(batch));
    CommitTo(tree, **store, Batch(Put("brief", "world", FrameKind::kStatic, {PoseInput{}})));
    CommitTo(tree, **store, Batch(DeleteFrame{"brief", false}));
    CommitTo(tree, **store, Batch(Put("m0", "a_first", FrameKind::kStatic, {PoseInput{}})));
    ASSERT_EQ(LogRows(path), 4);
  }
  auto store = SqliteStore::Open(path, options);
  ASSERT_TRUE(store.ok()) << store.status();
  auto state = (*store)->Load();
  ASSERT_TRUE(state.ok()) << state.status();
  ExpectSameState(*state, *tree.snapshot(), "loaded with the log");
  ASSERT_EQ(state->frames.size(), static_cast<size_t>(tree.snapshot()->frame_count()));
  EXPECT_TRUE(
      std::is_sorted(state->frames.begin(), state->frames.end(),
                     [](const FrameRecord& a, const FrameRecord& b) { return a.name < b.name; }));
  EXPECT_EQ(state->frames.front().name, "a_first");
  EXPECT_EQ(state->frames.back().name, "z_last");
  // Restored as a tree, it answers like the original.
  auto restored = FrameTree::Restore({}, state->revision, state->commit_time_ns, state->frames);
  ASSERT_TRUE(restored.ok()) << restored.status();
  ExpectSameState(*state, *(*restored)->snapshot(), "restored");
  store->reset();
  RemoveStore(path);
}

}  // namespace
}  // namespace frametree::store
