// A SQLite store written by the previous release (tests/store/testdata/sqlite_v3_log.db, see
// the README there): its `frames` table as of revision 5 and two log rows after it (one with a
// tombstone) load into the tree that wrote them.
#include <unistd.h>

#include <filesystem>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "store/sqlite_store.h"
#include "tests/store/legacy_data.h"

namespace frametree::store {
namespace {

using frametree::testing::ExpectLegacyFrame;
using frametree::testing::kLegacyT0;
using frametree::testing::LegacyDataPath;
using frametree::testing::LegacyFrames;

TEST(LegacySqlite, AFileOfThePreviousReleaseLoadsFrameForFrame) {
  const std::string dir =
      std::filesystem::temp_directory_path() / absl::StrCat("frametree-legacy-sqlite-", getpid());
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/store.db";
  std::filesystem::copy_file(LegacyDataPath("sqlite_v3_log.db"), path,
                             std::filesystem::copy_options::overwrite_existing);
  for (int open = 0; open < 2; ++open) {  // the second open reads the file the first closed
    SCOPED_TRACE(open);
    auto store = SqliteStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    auto state = (*store)->Load();
    ASSERT_TRUE(state.ok()) << state.status();
    EXPECT_EQ(state->revision, 7);
    EXPECT_EQ(state->commit_time_ns, kLegacyT0 + 7000);
    const auto want = LegacyFrames();
    ASSERT_EQ(state->frames.size(), want.size());
    for (size_t i = 0; i < want.size(); ++i) {
      ExpectLegacyFrame(state->frames[i], want[i], /*with_modified=*/true);
    }
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace frametree::store
