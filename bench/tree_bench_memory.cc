#include "tree_bench_memory.h"

#include <malloc.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <random>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "frametree/core/frame_tree.h"
#include "tree_bench_chains.h"
#include "tree_bench_tf2.h"

namespace frametree::tree_bench {
namespace {

size_t HeapInUse() {
  const struct mallinfo2 mi = mallinfo2();
  return mi.uordblks + mi.hblkhd;
}

constexpr int kMemFrames = 10'000;
constexpr int kMemSamples = 100;

// Frames: 100 chains ("robots") of 100 under "world"; samples arrive in ticks, one per frame
// per tick, in batches of `per_batch` frames (10,000: the whole fleet in one batch; 100: one
// batch per robot, as its publisher would send it). Returns heap bytes after `samples` ticks.
// With `settle`, one more one-sample batch follows, so the newest retained event is small.
size_t FrameTreeHeap(int samples, int32_t retained, int per_batch, bool settle = false) {
  const size_t before = HeapInUse();
  FrameTreeOptions options;
  options.retained_revisions = retained;
  auto tree = std::make_unique<FrameTree>(options);
  std::mt19937_64 rng(5);
  const RigidTransform X = ToRigid(RandomPose(rng));
  {
    WriteBatch b;
    PutFrame w;
    w.name = "world";
    w.poses.push_back(PoseInput{std::nullopt, RigidTransform::Identity()});
    b.ops.push_back(w);
    Check(tree->Commit(std::move(b)).ok());
  }
  for (int s = 0; s < samples; ++s) {
    for (int first = 0; first < kMemFrames; first += per_batch) {
      WriteBatch b;
      b.ops.reserve(per_batch);
      for (int i = first; i < first + per_batch; ++i) {
        PutFrame f;
        f.name = absl::StrCat("robot", i / 100, "/link", i % 100);
        f.parent = i % 100 == 0 ? "world" : absl::StrCat("robot", i / 100, "/link", i % 100 - 1);
        f.kind = FrameKind::kDynamic;
        f.poses.push_back(PoseInput{kT0 + s * kStep, X});
        b.ops.push_back(std::move(f));
      }
      Check(tree->Commit(std::move(b)).ok());
    }
  }
  if (settle) {
    WriteBatch b;
    PutFrame f;
    f.name = "robot0/link0";
    f.parent = "world";
    f.kind = FrameKind::kDynamic;
    f.poses.push_back(PoseInput{kT0 + samples * kStep, X});
    b.ops.push_back(std::move(f));
    Check(tree->Commit(std::move(b)).ok());
  }
  const size_t after = HeapInUse();
  tree.reset();
  return after - before;
}

size_t Tf2Heap(int samples) {
  const size_t before = HeapInUse();
  auto buffer = std::make_unique<tf2_baseline::Buffer>(10.0);
  std::mt19937_64 rng(5);
  const Pose p = RandomPose(rng);
  for (int s = 0; s < samples; ++s) {
    for (int i = 0; i < kMemFrames; ++i) {
      const std::string name = absl::StrCat("robot", i / 100, "/link", i % 100);
      const std::string parent =
          i % 100 == 0 ? "world" : absl::StrCat("robot", i / 100, "/link", i % 100 - 1);
      Check(buffer->Set(parent, name, kT0 + s * kStep, p));
    }
  }
  const size_t after = HeapInUse();
  buffer.reset();
  return after - before;
}

void Report(const char* what, size_t one, size_t full) {
  const double per_sample =
      static_cast<double>(full - one) / (static_cast<double>(kMemFrames) * (kMemSamples - 1));
  const double per_frame = static_cast<double>(one) / kMemFrames - per_sample;
  std::printf("%-50s heap %8.1f MB: %6.1f B/sample, %7.1f B/frame beyond its samples\n", what,
              static_cast<double>(full) / 1e6, per_sample, per_frame);
}

// The same fleet measured only in steady state: per sample from the growth between 50 and 100
// samples per frame, per frame from what 100 samples per frame leave beyond that.
void ReportSteady(const char* what, size_t half, size_t full) {
  const double per_sample =
      static_cast<double>(full - half) / (static_cast<double>(kMemFrames) * (kMemSamples / 2));
  const double per_frame = static_cast<double>(full) / kMemFrames - per_sample * kMemSamples;
  std::printf("%-50s heap %8.1f MB: %6.1f B/sample, %7.1f B/frame beyond its samples\n", what,
              static_cast<double>(full) / 1e6, per_sample, per_frame);
}

}  // namespace

int RunMemory() {
  std::printf("memory at %d frames x %d samples (glibc mallinfo2 heap in use, deltas)\n",
              kMemFrames, kMemSamples);
  Report("frametree, K=64 (default), 100-frame batches", FrameTreeHeap(1, 64, 100),
         FrameTreeHeap(kMemSamples, 64, 100));
  Report("frametree, K=64 (default), 10,000-frame batches", FrameTreeHeap(1, 64, kMemFrames),
         FrameTreeHeap(kMemSamples, 64, kMemFrames));
  Report("frametree, K=1, 10,000-frame batches", FrameTreeHeap(1, 1, kMemFrames),
         FrameTreeHeap(kMemSamples, 1, kMemFrames));
  Report("frametree, K=1, 10,000-frame batches, settled", FrameTreeHeap(1, 1, kMemFrames, true),
         FrameTreeHeap(kMemSamples, 1, kMemFrames, true));
  Report("tf2::BufferCore", Tf2Heap(1), Tf2Heap(kMemSamples));
  ReportSteady("steady: frametree, K=64 (default), 100-frame batches",
               FrameTreeHeap(kMemSamples / 2, 64, 100), FrameTreeHeap(kMemSamples, 64, 100));
  ReportSteady("steady: tf2::BufferCore", Tf2Heap(kMemSamples / 2), Tf2Heap(kMemSamples));
  return 0;
}

}  // namespace frametree::tree_bench
