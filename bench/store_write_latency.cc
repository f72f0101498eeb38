// The SQLite store's one-frame write latency after a bulk load: BULK static frames (world ->
// groups -> 99 leaves) go in batches of 10,000, then WRITES groups of one frame each (a new
// pose for one leaf); each such Append is timed. Prints the bulk load's time and the writes'
// p50, p99 and max in milliseconds. No gRPC: the tree stages each batch and the store makes
// it durable, as the server's committer does.
//
//   store_write_latency PATH [BULK=200000] [WRITES=400] [FOLD_STEP_FRAMES=the default]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "frametree/core/frame_tree.h"
#include "store/sqlite_store.h"

namespace {

using frametree::FrameKind;
using frametree::FrameTree;
using frametree::PoseInput;
using frametree::PutFrame;
using frametree::Quaternion;
using frametree::RigidTransform;
using frametree::Vector3;
using frametree::WriteBatch;
using Clock = std::chrono::steady_clock;

PutFrame Static(std::string name, std::string parent, double x) {
  PutFrame put;
  put.name = std::move(name);
  put.parent = std::move(parent);
  put.kind = FrameKind::kStatic;
  put.poses.push_back(PoseInput{std::nullopt, RigidTransform::FromRotationTranslation(
                                                  Quaternion(1, 0, 0, 0), Vector3(x, 0, 0))});
  return put;
}

bool Commit(FrameTree& tree, frametree::store::SqliteStore& store, WriteBatch batch) {
  if (absl::Status s = tree.Stage(std::move(batch)).status(); !s.ok()) {
    std::fprintf(stderr, "stage: %s\n", std::string(s.message()).c_str());
    return false;
  }
  if (absl::Status s = store.Append({tree.staged_snapshot()}); !s.ok()) {
    std::fprintf(stderr, "append: %s\n", std::string(s.message()).c_str());
    return false;
  }
  tree.PublishStaged();
  return true;
}

double Ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr,
                 "usage: store_write_latency PATH [BULK=200000] [WRITES=400] [FOLD_STEP_FRAMES]\n");
    return 2;
  }
  const std::string path = argv[1];
  const int bulk = argc > 2 ? std::atoi(argv[2]) : 200000;
  const int writes = argc > 3 ? std::atoi(argv[3]) : 400;
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((path + suffix).c_str());
  frametree::store::SqliteStoreOptions store_options;
  if (argc > 4) store_options.fold_step_frames = static_cast<size_t>(std::atoi(argv[4]));
  auto store = frametree::store::SqliteStore::Open(path, store_options);
  if (!store.ok()) {
    std::fprintf(stderr, "%s\n", std::string(store.status().message()).c_str());
    return 1;
  }
  frametree::FrameTreeOptions options;
  options.retained_revisions = 2;  // the bulk batches are not kept
  FrameTree tree(options);
  const Clock::time_point load_start = Clock::now();
  WriteBatch batch;
  batch.ops.push_back(Static("world", "", 0));
  for (int i = 1; i < bulk; ++i) {
    const int group = (i - 1) / 100, within = (i - 1) % 100;
    batch.ops.push_back(within == 0 ? Static(absl::StrCat("g", group), "world", i)
                                    : Static(absl::StrCat("g", group, "_l", within - 1),
                                             absl::StrCat("g", group), i));
    if (batch.ops.size() == 10000 || i == bulk - 1) {
      if (!Commit(tree, **store, std::move(batch))) return 1;
      batch = WriteBatch();
    }
  }
  const double load_ms = Ms(Clock::now() - load_start);
  std::vector<double> ms;
  ms.reserve(static_cast<size_t>(writes));
  const int groups = std::max(1, (bulk - 1) / 100);
  for (int w = 0; w < writes; ++w) {
    const int group = (w * 7919) % groups;
    WriteBatch one;
    one.ops.push_back(Static(absl::StrCat("g", group, "_l", w % 99), absl::StrCat("g", group), w));
    const Clock::time_point start = Clock::now();
    if (!Commit(tree, **store, std::move(one))) return 1;
    ms.push_back(Ms(Clock::now() - start));
  }
  std::vector<double> sorted = ms;
  std::sort(sorted.begin(), sorted.end());
  auto at = [&](double q) {
    return sorted[std::min(sorted.size() - 1, static_cast<size_t>(q * sorted.size()))];
  };
  int slow = 0;
  for (double x : ms) slow += x > 10 ? 1 : 0;
  std::printf(
      "bulk %d frames: %.0f ms; %d one-frame writes: p50 %.2f ms, p99 %.2f ms, max %.2f ms, "
      "%d over 10 ms\n",
      bulk, load_ms, writes, at(0.50), at(0.99), sorted.back(), slow);
  if (std::getenv("STORE_WRITE_LATENCY_SLOW") != nullptr) {
    for (size_t w = 0; w < ms.size(); ++w) {
      if (ms[w] > 1.0) std::printf("  write %zu: %.2f ms\n", w, ms[w]);
    }
  }
  store->reset();
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((path + suffix).c_str());
  return 0;
}
