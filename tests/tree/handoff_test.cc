// A reader thread and the committing thread take turns on one snapshot slot: the reader reads
// the newest snapshot and drops it, then the committer evicts it and reuses the same object for
// a later revision. The turns are passed with relaxed atomics on purpose, so that the only
// happens-before edge from the reader's reads to the committer's overwrite is the tree's own
// (FrameTree::RecycleLocked's acquire of sole ownership): under ThreadSanitizer, this test
// fails if that edge is missing (see FRAMETREE_TSAN_PLANTED_RACE in the README).
#include <atomic>
#include <cmath>
#include <cstdint>
#include <memory>
#include <thread>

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

constexpr TimeNs kMs = 1'000'000;
constexpr int kRounds = 200;

// Revision r puts `mover` at x = r, stamped r ms.
WriteBatch Move(int64_t r) {
  return Batch(Dynamic("mover", "world", {{r * kMs, Translation(static_cast<double>(r), 0, 0)}}));
}

void Await(const std::atomic<int>& turn, int value) {
  while (turn.load(std::memory_order_relaxed) != value) std::this_thread::yield();
}

TEST(SnapshotHandoff, TheCommitterReusesTheSnapshotAReaderDropped) {
  FrameTreeOptions options;
  options.retained_revisions = 1;  // every commit evicts the snapshot the reader just read
  FrameTree tree(options);
  PutFrame mover = Dynamic("mover", "world", {{2 * kMs, Translation(2, 0, 0)}});
  MustCommit(tree, Batch(Static("world", "", RigidTransform::Identity())));
  MustCommit(tree, Batch(mover));
  std::atomic<int> turn{1};  // odd: the reader's turn; even: the committer's
  int failures = 0;          // written by the reader only, read after join
  std::thread reader([&] {
    for (int i = 0; i < kRounds; ++i) {
      Await(turn, 2 * i + 1);
      std::shared_ptr<const Snapshot> snap = tree.snapshot();
      const int64_t r = snap->revision();
      absl::StatusOr<LookupResult> wm = snap->Lookup("world", "mover");
      if (!wm.ok() || wm->time_ns != r * kMs ||
          std::abs(wm->X_TS.translation().x - static_cast<double>(r)) > 1e-12) {
        ++failures;
      }
      snap.reset();
      turn.store(2 * i + 2, std::memory_order_relaxed);
    }
  });
  int handoffs = 0;  // rounds in which the reader's snapshot was kept for reuse
  for (int i = 0; i < kRounds; ++i) {
    Await(turn, 2 * i + 2);
    // The first commit evicts the reader's snapshot into the spares, the second reuses it.
    const int64_t recycled = tree.recycled_snapshots();
    MustCommit(tree, Move(tree.revision() + 1));
    if (tree.recycled_snapshots() == recycled + 1) ++handoffs;
    MustCommit(tree, Move(tree.revision() + 1));
    turn.store(2 * i + 3, std::memory_order_relaxed);
  }
  reader.join();
  EXPECT_EQ(failures, 0);
  // All but the rounds in which the mover's sample buffer grew (a commit off the fast path,
  // which takes no spare, so the spares were full).
  EXPECT_GE(handoffs, kRounds * 9 / 10);
  EXPECT_EQ(tree.revision(), 2 + 2 * kRounds);
}

}  // namespace
}  // namespace frametree
