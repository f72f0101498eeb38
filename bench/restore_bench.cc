// What a restart costs, by tree size: FrameTree::Restore of N records (in name order, as a
// store returns them, and children before parents), and SqliteStore::Load followed by
// Restore of a store holding N frames (the server's start before it serves). The tree is the
// scale workload's: world -> N/100 groups -> 99 leaves each. Growth from 1e5 to 1e6 should be
// about 10x (linear); time per frame is reported as a counter.
//
//   restore_bench [--benchmark_filter=...]   (the stores are built once under $TMPDIR)
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "benchmark/benchmark.h"
#include "frametree/core/frame_tree.h"
#include "store/sqlite_store.h"

namespace {

using frametree::FrameKind;
using frametree::FrameRecord;
using frametree::FrameTree;
using frametree::PoseInput;
using frametree::PutFrame;
using frametree::Quaternion;
using frametree::RigidTransform;
using frametree::Sample;
using frametree::Vector3;
using frametree::WriteBatch;

// The i-th frame of the workload: 0 is world, then each group followed by its leaves.
void Frame(int i, std::string* name, std::string* parent, double* x) {
  if (i == 0) {
    *name = "world";
    parent->clear();
    *x = 0;
    return;
  }
  const int group = (i - 1) / 100, within = (i - 1) % 100;
  if (within == 0) {
    *name = absl::StrCat("g", group);
    *parent = "world";
  } else {
    *name = absl::StrCat("g", group, "_l", within - 1);
    *parent = absl::StrCat("g", group);
  }
  *x = 0.001 * i;
}

std::vector<FrameRecord> Records(int n, bool children_first) {
  std::vector<FrameRecord> records(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    FrameRecord& r = records[static_cast<size_t>(i)];
    double x;
    Frame(i, &r.name, &r.parent, &x);
    r.samples.push_back(Sample{
        0, RigidTransform::FromRotationTranslation(Quaternion(1, 0, 0, 0), Vector3(x, 0, 0))});
    r.modified_revision = 1;
  }
  if (children_first) {
    std::reverse(records.begin(), records.end());
  } else {
    std::sort(records.begin(), records.end(),
              [](const FrameRecord& a, const FrameRecord& b) { return a.name < b.name; });
  }
  return records;
}

void BM_Restore(benchmark::State& state, bool children_first) {
  const int n = static_cast<int>(state.range(0));
  const std::vector<FrameRecord> records = Records(n, children_first);
  for (auto _ : state) {
    auto tree = FrameTree::Restore({}, 1, 0, records);
    if (!tree.ok()) state.SkipWithError(std::string(tree.status().message()).c_str());
    benchmark::DoNotOptimize(tree);
  }
  state.counters["ns_per_frame"] =
      benchmark::Counter(static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate |
                                                     benchmark::Counter::kInvert);
}

// A store of n frames written through the tree in batches of 10,000 (built once per size and
// kept for later runs), folded on close.
std::string StoreOf(int n) {
  const char* tmp = std::getenv("TMPDIR");
  const std::string path =
      absl::StrCat(tmp != nullptr ? tmp : "/tmp", "/frametree-restore-bench-", n, ".db");
  if (auto existing = frametree::store::SqliteStore::Open(path); existing.ok()) {
    auto state = (*existing)->Load();
    if (state.ok() && static_cast<int>(state->frames.size()) == n) return path;
  }
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((path + suffix).c_str());
  auto store = frametree::store::SqliteStore::Open(path);
  if (!store.ok()) return "";
  frametree::FrameTreeOptions options;
  options.retained_revisions = 2;  // the batches are not kept
  FrameTree tree(options);
  for (int first = 0; first < n; first += 10000) {
    WriteBatch batch;
    for (int i = first; i < std::min(n, first + 10000); ++i) {
      PutFrame put;
      double x;
      Frame(i, &put.name, &put.parent, &x);
      put.kind = FrameKind::kStatic;
      put.poses.push_back(PoseInput{std::nullopt, RigidTransform::FromRotationTranslation(
                                                      Quaternion(1, 0, 0, 0), Vector3(x, 0, 0))});
      batch.ops.push_back(std::move(put));
    }
    if (!tree.Stage(std::move(batch)).ok()) return "";
    if (!(*store)->Append({tree.staged_snapshot()}).ok()) return "";
    tree.PublishStaged();
  }
  if (!(*store)->Close().ok()) return "";
  return path;
}

void BM_LoadAndRestore(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const std::string path = StoreOf(n);
  if (path.empty()) {
    state.SkipWithError("cannot build the store");
    return;
  }
  for (auto _ : state) {
    auto store = frametree::store::SqliteStore::Open(path);
    if (!store.ok()) {
      state.SkipWithError(std::string(store.status().message()).c_str());
      break;
    }
    auto loaded = (*store)->Load();
    if (!loaded.ok()) {
      state.SkipWithError(std::string(loaded.status().message()).c_str());
      break;
    }
    auto tree = FrameTree::Restore({}, loaded->revision, loaded->commit_time_ns, loaded->frames);
    if (!tree.ok()) state.SkipWithError(std::string(tree.status().message()).c_str());
    benchmark::DoNotOptimize(tree);
  }
  state.counters["ns_per_frame"] =
      benchmark::Counter(static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate |
                                                     benchmark::Counter::kInvert);
}

BENCHMARK_CAPTURE(BM_Restore, name_order, false)
    ->Arg(10'000)
    ->Arg(100'000)
    ->Arg(1'000'000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Restore, children_first, true)
    ->Arg(10'000)
    ->Arg(100'000)
    ->Arg(1'000'000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_LoadAndRestore)
    ->Arg(10'000)
    ->Arg(100'000)
    ->Arg(1'000'000)
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
