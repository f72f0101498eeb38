// A model-based test of the SQLite store: random operation sequences go through the frame tree
// (the model) and the store, with the stored contents compared to the tree after every step,
// after a simulated crash and after reopening the file.
#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "store/sqlite_store.h"
#include "tests/store/sqlite_test_util.h"

namespace frametree::store {
namespace {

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

// The fold period under test: 3 groups (a fold every few steps, so that reopening finds the
// last step folded or not, in turn), and the default; and the fold's step: the default (every
// fold here completes in the group that starts it) and 1 (each group writes 1 + twice its own
// frames, so folds run over several groups and crashes fall in their middle).
struct FoldParams {
  int every;  // 0: the default
  size_t step;
};

class StoreModel : public testing::TestWithParam<FoldParams> {
 protected:
  SqliteStoreOptions Options() const {
    SqliteStoreOptions options;
    if (GetParam().every > 0) options.fold_every_groups = GetParam().every;
    if (GetParam().step > 0) options.fold_step_frames = GetParam().step;
    return options;
  }
  bool stepped() const { return GetParam().step > 0; }
};

TEST_P(StoreModel, RandomOperationsMatchTheTreeAfterEveryStepAfterCrashesAndAfterReopen) {
  const std::string path =
      TempPath(absl::StrCat("model-", GetParam().every, "-", GetParam().step, ".db"));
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
  int fold_steps = 0;  // groups in the middle of a fold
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
    // right after a fold. With folds in steps, each step leaves at least one frame fewer
    // pending (13 names at most) and a reopen counts every frame of the log pending again
    // (once per fold at most: a fold lasts fewer steps than the 23 between reopens).
    const int64_t log_rows = SqlInt(path, "SELECT COUNT(*) FROM log");
    ASSERT_LT(log_rows, store_options.fold_every_groups + (stepped() ? 2 * 13 : 0))
        << "step " << step;
    if (!group.empty()) (log_rows == 0 ? folded_steps : logged_steps)++;
    if (log_rows >= store_options.fold_every_groups) ++fold_steps;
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
  EXPECT_GT(folded_steps, GetParam().every == 3 ? (stepped() ? 20 : 50) : 1);
  if (stepped()) {
    EXPECT_GT(fold_steps, 50);
  } else {
    EXPECT_EQ(fold_steps, 0);
    EXPECT_EQ(max_log_rows, store_options.fold_every_groups - 1);
  }
  RemoveStore(path);
}

INSTANTIATE_TEST_SUITE_P(FoldEvery, StoreModel,
                         testing::Values(FoldParams{3, 0}, FoldParams{0, 0}, FoldParams{3, 1}),
                         [](const testing::TestParamInfo<FoldParams>& info) {
                           std::string name = info.param.every == 0
                                                  ? std::string("Default")
                                                  : absl::StrCat(info.param.every, "Groups");
                           if (info.param.step > 0) absl::StrAppend(&name, "Step", info.param.step);
                           return name;
                         });

}  // namespace
}  // namespace frametree::store
