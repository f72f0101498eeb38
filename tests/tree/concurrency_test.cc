// Readers and a writer at once: a batch that moves two frames together is never seen
// half-applied, and every read sees exactly one revision. Run it under FRAMETREE_TSAN too.
#include <atomic>
#include <cmath>
#include <thread>
#include <vector>

#include "frametree/core/frame_tree.h"
#include "gtest/gtest.h"
#include "tree_test_util.h"

namespace frametree {
namespace {

using testing::Batch;
using testing::Dynamic;
using testing::MustCommit;
using testing::Static;
using testing::Translation;

constexpr int kBatches = 20000;
constexpr TimeNs kMs = 1'000'000;

// Revision r (>= 2) puts both `left` and `right` at x = r and adds a sample x = r at stamp r ms
// to the dynamic `mover`, all in one batch: every consistent snapshot has X_left_right = I and
// X_world_left.x == X_world_mover.x == its revision.
void Writer(FrameTree* tree) {
  for (int i = 0; i < kBatches; ++i) {
    const int64_t r = tree->revision() + 1;
    const double x = static_cast<double>(r);
    MustCommit(*tree, Batch(Static("left", "world", Translation(x, 0, 0)),
                            Static("right", "world", Translation(x, 0, 0)),
                            Dynamic("mover", "world", {{r * kMs, Translation(x, 0, 0)}})));
  }
}

// Round-off of composing two unit-scale translations: far below 1e-9.
constexpr double kTol = 1e-9;

void Reader(const FrameTree* tree, bool use_handle, std::atomic<bool>* done,
            std::atomic<int64_t>* reads, std::atomic<int64_t>* revisions_seen,
            std::atomic<int>* failures) {
  SnapshotReader handle(*tree);
  int64_t last_revision = 0;
  int64_t n = 0;
  while (!done->load(std::memory_order_acquire)) {
    std::shared_ptr<const Snapshot> owned;
    const Snapshot* snap;
    if (use_handle) {
      snap = &handle.Get();
    } else {
      owned = tree->snapshot();
      snap = owned.get();
    }
    const int64_t r = snap->revision();
    if (r < last_revision) failures->fetch_add(1);  // revisions never go back
    if (r != last_revision) revisions_seen->fetch_add(1);
    last_revision = r;
    if (r < 2) continue;
    auto lr = snap->Lookup("left", "right");
    auto wl = snap->Lookup("world", "left");
    auto wm = snap->Lookup("world", "mover", LookupTime::Latest());
    auto wm_at = snap->Lookup("world", "mover", LookupTime::At(r * kMs));
    if (!lr.ok() || !wl.ok() || !wm.ok() || !wm_at.ok()) {
      failures->fetch_add(1);
      continue;
    }
    const bool consistent = lr->X_TS.translation().Norm() < kTol && lr->revision == r &&
                            std::abs(wl->X_TS.translation().x - static_cast<double>(r)) < kTol &&
                            std::abs(wm->X_TS.translation().x - static_cast<double>(r)) < kTol &&
                            std::abs(wm_at->X_TS.translation().x - static_cast<double>(r)) < kTol;
    if (!consistent) failures->fetch_add(1);
    ++n;
  }
  reads->fetch_add(n);
}

class ConcurrencyTest : public ::testing::TestWithParam<bool> {};

TEST_P(ConcurrencyTest, ReadersNeverSeeAHalfAppliedBatch) {
  FrameTreeOptions options;
  options.retained_revisions = 8;
  FrameTree tree(options);
  PutFrame mover = Dynamic("mover", "world", {{kMs, Translation(1, 0, 0)}});
  mover.history = HistoryLimits{50 * kMs, 20};  // the writer trims constantly
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity()),
                         Static("left", "world", Translation(1, 0, 0)),
                         Static("right", "world", Translation(1, 0, 0)), mover));
  std::atomic<bool> done{false};
  std::atomic<int64_t> reads{0};
  std::atomic<int64_t> revisions_seen{0};
  std::atomic<int> failures{0};
  std::vector<std::thread> readers;
  for (int i = 0; i < 3; ++i) {
    readers.emplace_back(Reader, &tree, GetParam(), &done, &reads, &revisions_seen, &failures);
  }
  std::thread writer(Writer, &tree);
  writer.join();
  done.store(true, std::memory_order_release);
  for (auto& t : readers) t.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_GT(reads.load(), 0);
  // The readers overlapped the writer: they saw several revisions, not only the last one.
  EXPECT_GT(revisions_seen.load(), 3);
  EXPECT_EQ(tree.revision(), kBatches + 1);
  // Retained snapshots are still whole.
  for (int64_t r = tree.oldest_retained_revision(); r <= tree.revision(); ++r) {
    auto snap = tree.SnapshotAt(r);
    ASSERT_TRUE(snap.ok());
    auto wm = (*snap)->Lookup("world", "mover");
    ASSERT_TRUE(wm.ok());
    EXPECT_NEAR(wm->X_TS.translation().x, static_cast<double>(r), kTol);
  }
}

INSTANTIATE_TEST_SUITE_P(SharedPointerAndReaderHandle, ConcurrencyTest, ::testing::Bool());

}  // namespace
}  // namespace frametree
