// The SQLite store's checkpoints off the write path (store/sqlite_checkpointer.h): once the WAL
// passes background_checkpoint_pages the store's own thread checkpoints it; the WAL stays
// bounded however many groups are written; a close leaves no WAL and every write reloads; with
// the option at 0 no thread checkpoints (SQLite's auto-checkpoint does, inside the commits).
#include <sys/stat.h>

#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "gtest/gtest.h"
#include "store/sqlite_store.h"
#include "tests/store/sqlite_test_util.h"

namespace frametree::store {
namespace {

int64_t FileSize(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 ? static_cast<int64_t>(st.st_size) : -1;
}

// `groups` groups of 20 new static frames each.
void WriteGroups(FrameTree& tree, SqliteStore& store, int first, int groups) {
  for (int g = first; g < first + groups; ++g) {
    WriteBatch batch;
    for (int i = 0; i < 20; ++i) {
      batch.ops.push_back(Put(absl::StrCat("g", g, "_", i), "world", FrameKind::kStatic,
                              {PoseInput{{}, RigidTransform::Identity()}}));
    }
    CommitTo(tree, store, std::move(batch));
  }
}

// A new store at `path` (removed first) with only "world" committed, through `tree`.
std::unique_ptr<SqliteStore> OpenWithWorld(const std::string& path,
                                           const SqliteStoreOptions& options, FrameTree& tree) {
  RemoveStore(path);
  auto opened = SqliteStore::Open(path, options);
  EXPECT_TRUE(opened.ok()) << opened.status();
  if (!opened.ok()) return nullptr;
  CommitTo(tree, **opened, Batch(Put("world", "", FrameKind::kStatic, {PoseInput{}})));
  return *std::move(opened);
}

// Opens the closed store at `path` again: it loads as `tree` stands; `frames` gets how many
// frames it loaded. Removes the store.
void ExpectReloadsAs(const std::string& path, const SqliteStoreOptions& options,
                     const FrameTree& tree, size_t* frames = nullptr) {
  auto reopened = SqliteStore::Open(path, options);
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  auto state = (*reopened)->Load();
  ASSERT_TRUE(state.ok()) << state.status();
  ExpectSameState(*state, *tree.snapshot(), "after reopen");
  if (frames != nullptr) *frames = state->frames.size();
  reopened->reset();
  RemoveStore(path);
}

TEST(SqliteCheckpointer, TheStoresThreadCheckpointsAndTheWalStaysBounded) {
  const std::string path = TempPath("checkpointer.db");
  SqliteStoreOptions options;
  options.background_checkpoint_pages = 20;
  FrameTree tree;
  std::unique_ptr<SqliteStore> store = OpenWithWorld(path, options, tree);
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(store->background_checkpoints(), 0);
  WriteGroups(tree, *store, 0, 60);
  const absl::Time deadline = absl::Now() + absl::Seconds(10);
  while (store->background_checkpoints() == 0 && absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(5));
  }
  EXPECT_GT(store->background_checkpoints(), 0);
  // Many more groups: the WAL (frames of a 24-byte header and a 4 KiB page) never grows far
  // past 8 x 20 pages, the inline bound, however the thread keeps up.
  int64_t largest_wal = 0;
  for (int round = 0; round < 20; ++round) {
    WriteGroups(tree, *store, 60 + 30 * round, 30);
    largest_wal = std::max(largest_wal, FileSize(path + "-wal"));
  }
  EXPECT_GT(largest_wal, 0);
  EXPECT_LT(largest_wal, (8 * 20 + 64) * (4096 + 24) + 32) << "the WAL grew unbounded";
  ASSERT_TRUE(store->Close().ok());
  EXPECT_EQ(FileSize(path + "-wal"), -1) << "a clean close leaves no WAL";
  size_t frames = 0;
  ExpectReloadsAs(path, options, tree, &frames);
  EXPECT_EQ(frames, 1u + 20u * (60 + 30 * 20));
}

TEST(SqliteCheckpointer, ZeroLeavesCheckpointsToSqlite) {
  const std::string path = TempPath("checkpointer-off.db");
  SqliteStoreOptions options;
  options.background_checkpoint_pages = 0;
  FrameTree tree;
  std::unique_ptr<SqliteStore> store = OpenWithWorld(path, options, tree);
  ASSERT_NE(store, nullptr);
  WriteGroups(tree, *store, 0, 300);
  EXPECT_EQ(store->background_checkpoints(), 0);
  // SQLite's auto-checkpoint (1,000 pages) bounds it instead.
  EXPECT_LT(FileSize(path + "-wal"), (1000 + 200) * (4096 + 24) + 32);
  ASSERT_TRUE(store->Close().ok());
  ExpectReloadsAs(path, options, tree);
}

}  // namespace
}  // namespace frametree::store
