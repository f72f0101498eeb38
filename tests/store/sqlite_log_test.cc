// The SQLite store's write-behind log: replay, folds and their bounds, malformed and damaged
// rows, injected statement failures, and the fold on close.
#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "store/sqlite_store.h"
#include "tests/store/sqlite_test_util.h"

namespace frametree::store {
namespace {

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

}  // namespace
}  // namespace frametree::store
