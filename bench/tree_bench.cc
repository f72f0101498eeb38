// tree_bench: the frame tree beside tf2::BufferCore (Debian's libtf2-dev), same workloads.
//
//   tree_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//   tree_bench --memory   (heap bytes per sample and per frame at 10,000 frames x 100 samples,
//                          measured with glibc's mallinfo2, then exits)
//   tree_bench --count WORKLOAD N   (runs N iterations of one workload in CountedLoop, for
//                          instruction counts that do not depend on the machine's load:
//     valgrind --tool=callgrind --collect-atstart=no --toggle-collect='*CountedLoop*'
//       tree_bench --count insert_one_frametree 20000
//   then Ir / N is the instructions per iteration; `tree_bench --count list` names them)
//
// Workloads: a root "world" with two chains a1..aD and b1..bD (D = 1, 4, 16, 64), every edge
// dynamic with 20 stamps 10 ms apart. Leaf-to-root is world <- aD (D edges), leaf-to-leaf is
// bD <- aD (2D edges). "Latest": frametree LATEST vs tf2 lookupTransform(.., ros::Time(0));
// "Interp": a time between two stamps; "TimeTravel": aD at t1, bD at t2, through world.
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "benchmark/benchmark.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/quaternion.h"
#include "frametree/core/rigid_transform.h"
#include "tree_bench_chains.h"
#include "tree_bench_memory.h"
#include "tree_bench_tf2.h"

namespace frametree::tree_bench {
namespace {

// ---- lookups ----

void BM_Latest_LeafToRoot_FrameTree(benchmark::State& state) {
  Chains c(static_cast<int>(state.range(0)));
  auto snap = c.tree.snapshot();
  for (auto _ : state) {
    auto r = snap->Lookup("world", c.leaf_a, LookupTime::Latest());
    Check(r.ok());
    benchmark::DoNotOptimize(r);
  }
}
void BM_Latest_LeafToRoot_FrameTreeById(benchmark::State& state) {
  Chains c(static_cast<int>(state.range(0)));
  auto snap = c.tree.snapshot();
  const FrameId t = snap->Find("world"), s = snap->Find(c.leaf_a);
  for (auto _ : state) {
    auto r = snap->Lookup(t, s, LookupTime::Latest());
    Check(r.ok());
    benchmark::DoNotOptimize(r);
  }
}
void BM_Latest_LeafToRoot_Tf2(benchmark::State& state) {
  Chains c(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    Pose r;
    Check(c.tf2.Lookup("world", c.leaf_a, 0, &r));
    benchmark::DoNotOptimize(r);
  }
}
void BM_Latest_LeafToLeaf_FrameTree(benchmark::State& state) {
  Chains c(static_cast<int>(state.range(0)));
  auto snap = c.tree.snapshot();
  for (auto _ : state) {
    auto r = snap->Lookup(c.leaf_b, c.leaf_a, LookupTime::Latest());
    Check(r.ok());
    benchmark::DoNotOptimize(r);
  }
}
void BM_Latest_LeafToLeaf_Tf2(benchmark::State& state) {
  Chains c(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    Pose r;
    Check(c.tf2.Lookup(c.leaf_b, c.leaf_a, 0, &r));
    benchmark::DoNotOptimize(r);
  }
}
void BM_LatestCommon_LeafToRoot_FrameTree(benchmark::State& state) {
  Chains c(static_cast<int>(state.range(0)));
  auto snap = c.tree.snapshot();
  for (auto _ : state) {
    auto r = snap->Lookup("world", c.leaf_a, LookupTime::LatestCommon());
    Check(r.ok());
    benchmark::DoNotOptimize(r);
  }
}

template <Interpolation kMethod>
void BM_Interp_LeafToRoot_FrameTree(benchmark::State& state) {
  Chains c(static_cast<int>(state.range(0)));
  auto snap = c.tree.snapshot();
  for (auto _ : state) {
    auto r = snap->Lookup("world", c.leaf_a, LookupTime::At(kInterpTime), LookupOptions{kMethod});
    Check(r.ok());
    benchmark::DoNotOptimize(r);
  }
}
void BM_Interp_LeafToRoot_Tf2(benchmark::State& state) {
  Chains c(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    Pose r;
    Check(c.tf2.Lookup("world", c.leaf_a, kInterpTime, &r));
    benchmark::DoNotOptimize(r);
  }
}
template <Interpolation kMethod>
void BM_Interp_LeafToLeaf_FrameTree(benchmark::State& state) {
  Chains c(static_cast<int>(state.range(0)));
  auto snap = c.tree.snapshot();
  for (auto _ : state) {
    auto r = snap->Lookup(c.leaf_b, c.leaf_a, LookupTime::At(kInterpTime), LookupOptions{kMethod});
    Check(r.ok());
    benchmark::DoNotOptimize(r);
  }
}
void BM_Interp_LeafToLeaf_Tf2(benchmark::State& state) {
  Chains c(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    Pose r;
    Check(c.tf2.Lookup(c.leaf_b, c.leaf_a, kInterpTime, &r));
    benchmark::DoNotOptimize(r);
  }
}

constexpr TimeNs kTravelT1 = kT0 + 4 * kStep + 1'000'000;
constexpr TimeNs kTravelT2 = kT0 + 15 * kStep + 7'000'000;

void BM_TimeTravel_FrameTree(benchmark::State& state) {
  Chains c(static_cast<int>(state.range(0)));
  auto snap = c.tree.snapshot();
  for (auto _ : state) {
    auto r = snap->LookupTimeTravel(c.leaf_b, LookupTime::At(kTravelT1), c.leaf_a,
                                    LookupTime::At(kTravelT2), "world",
                                    LookupOptions{Interpolation::kSlerpLerp});
    Check(r.ok());
    benchmark::DoNotOptimize(r);
  }
}
void BM_TimeTravel_Tf2(benchmark::State& state) {
  Chains c(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    Pose r;
    Check(c.tf2.LookupTimeTravel(c.leaf_b, kTravelT1, c.leaf_a, kTravelT2, "world", &r));
    benchmark::DoNotOptimize(r);
  }
}

// ---- inserts ----

// The batches the insert benchmarks and their --count loops commit, built afresh each call (as
// the server builds one from each request).
WriteBatch OneSampleBatch(const std::string& name, const std::string& parent, TimeNs t,
                          const RigidTransform& X) {
  WriteBatch b;
  PutFrame f;
  f.name = name;
  f.parent = parent;
  f.kind = FrameKind::kDynamic;
  f.poses.push_back(PoseInput{t, X});
  b.ops.push_back(std::move(f));
  return b;
}
// A publisher's tick on chain a: one sample for each of its first `edges` edges, a1..a<edges>.
WriteBatch TickBatch(int edges, TimeNs t, const RigidTransform& X) {
  WriteBatch b;
  b.ops.reserve(static_cast<std::size_t>(edges));
  for (int i = 1; i <= edges; ++i) {
    PutFrame f;
    f.name = Name('a', i);
    f.parent = Name('a', i - 1);
    f.kind = FrameKind::kDynamic;
    f.poses.push_back(PoseInput{t, X});
    b.ops.push_back(std::move(f));
  }
  return b;
}

// One sample per iteration onto the leaf a16 of a depth-16 chain, stamps 1 ms apart, each side
// with its default history (BENCHMARKS.md, insert rows). The judged pair, both prepared: a full
// FrameTree::CommitSample of one PreparedSample against tf2 re-sending one TransformStamped.
void BM_InsertOne_FrameTree(benchmark::State& state) {
  Chains c(16);
  std::mt19937_64 rng(7);
  const RigidTransform X = ToRigid(RandomPose(rng));
  TimeNs t = kT0 + kStamps * kStep;
  PreparedSample prepared(c.leaf_a, Name('a', 15));
  for (auto _ : state) {
    Check(c.tree.CommitSample(prepared, PoseInput{t, X}).ok());
    t += 1'000'000;
  }
}
// Reported, not judged: the caller builds a one-op WriteBatch every iteration and commits it
// with FrameTree::Commit, as the server does for each request.
void BM_InsertOne_FrameTreeBuildBatch(benchmark::State& state) {
  Chains c(16);
  std::mt19937_64 rng(7);
  const RigidTransform X = ToRigid(RandomPose(rng));
  TimeNs t = kT0 + kStamps * kStep;
  const std::string parent = Name('a', 15);
  for (auto _ : state) {
    Check(c.tree.Commit(OneSampleBatch(c.leaf_a, parent, t, X)).ok());
    t += 1'000'000;
  }
}
void BM_InsertOne_Tf2(benchmark::State& state) {
  Chains c(16);
  std::mt19937_64 rng(7);
  const Pose p = RandomPose(rng);
  TimeNs t = kT0 + kStamps * kStep;
  const int m = c.tf2.Prepare(Name('a', 15), c.leaf_a, p);
  for (auto _ : state) {
    Check(c.tf2.SetPrepared(m, t));
    t += 1'000'000;
  }
}
// Reported, not judged: tf2 building the message for every call (as a publisher does), the
// counterpart of BM_InsertOne_FrameTreeBuildBatch.
void BM_InsertOne_Tf2BuildMessage(benchmark::State& state) {
  Chains c(16);
  std::mt19937_64 rng(7);
  const Pose p = RandomPose(rng);
  TimeNs t = kT0 + kStamps * kStep;
  const std::string parent = Name('a', 15);
  for (auto _ : state) {
    Check(c.tf2.Set(parent, c.leaf_a, t, p));
    t += 1'000'000;
  }
}
// A publisher's tick: one sample for each of the 64 edges of a chain, as one batch (tf2: 64
// setTransform calls). Reported per sample.
void BM_InsertTick64_FrameTree(benchmark::State& state) {
  Chains c(64);
  std::mt19937_64 rng(7);
  const RigidTransform X = ToRigid(RandomPose(rng));
  TimeNs t = kT0 + kStamps * kStep;
  for (auto _ : state) {
    Check(c.tree.Commit(TickBatch(64, t, X)).ok());
    t += 1'000'000;
  }
  state.SetItemsProcessed(state.iterations() * 64);
}
void BM_InsertTick64_Tf2(benchmark::State& state) {
  Chains c(64);
  std::mt19937_64 rng(7);
  const Pose p = RandomPose(rng);
  TimeNs t = kT0 + kStamps * kStep;
  std::vector<int> msgs;
  for (int i = 1; i <= 64; ++i) msgs.push_back(c.tf2.Prepare(Name('a', i - 1), Name('a', i), p));
  for (auto _ : state) {
    for (int m : msgs) Check(c.tf2.SetPrepared(m, t));
    t += 1'000'000;
  }
  state.SetItemsProcessed(state.iterations() * 64);
}

// ---- readers while a writer commits 1,000 batches/s ----

// A writer thread: every 1 ms, one batch with a new sample on each edge of chain a.
class BackgroundWriter {
 public:
  template <typename Fn>
  explicit BackgroundWriter(Fn write) {
    thread_ = std::thread([this, write]() mutable {
      auto next = std::chrono::steady_clock::now();
      int64_t k = 0;
      while (!stop_.load(std::memory_order_relaxed)) {
        write(k++);
        next += std::chrono::milliseconds(1);
        std::this_thread::sleep_until(next);
      }
      batches_ = k;
    });
  }
  int64_t Stop() {
    stop_.store(true);
    thread_.join();
    return batches_;
  }

 private:
  std::atomic<bool> stop_{false};
  int64_t batches_ = 0;
  std::thread thread_;
};

std::unique_ptr<Chains> g_chains;
std::unique_ptr<BackgroundWriter> g_writer;
std::chrono::steady_clock::time_point g_start;

void StartWriter(bool frametree_side) {
  g_chains = std::make_unique<Chains>(16);
  Chains* c = g_chains.get();
  std::mt19937_64 rng(11);
  const Pose p = RandomPose(rng);
  const RigidTransform X = ToRigid(p);
  g_start = std::chrono::steady_clock::now();
  g_writer = std::make_unique<BackgroundWriter>([c, p, X, frametree_side](int64_t k) {
    const TimeNs t = kT0 + kStamps * kStep + k * 1'000'000;
    if (frametree_side) {
      Check(c->tree.Commit(TickBatch(16, t, X)).ok());
    } else {
      for (int i = 1; i <= 16; ++i) Check(c->tf2.Set(Name('a', i - 1), Name('a', i), t, p));
    }
  });
}

void StopWriter(benchmark::State& state) {
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - g_start).count();
  state.counters["writer_batches_per_s"] = static_cast<double>(g_writer->Stop()) / seconds;
  g_writer.reset();
  g_chains.reset();
}

void BM_ReadersWithWriter_FrameTree(benchmark::State& state) {
  if (state.thread_index() == 0) StartWriter(true);
  std::unique_ptr<SnapshotReader> reader;
  for (auto _ : state) {
    if (!reader) reader = std::make_unique<SnapshotReader>(g_chains->tree);
    auto r = reader->Get().Lookup("world", g_chains->leaf_a, LookupTime::Latest());
    Check(r.ok());
    benchmark::DoNotOptimize(r);
  }
  reader.reset();
  state.SetItemsProcessed(state.iterations());
  if (state.thread_index() == 0) StopWriter(state);
}
// Same, taking FrameTree::snapshot() (a shared_ptr copy under a short lock) for every lookup,
// as a server that does not keep a per-thread reader would.
void BM_ReadersWithWriter_FrameTreeSnapshotEach(benchmark::State& state) {
  if (state.thread_index() == 0) StartWriter(true);
  for (auto _ : state) {
    auto r = g_chains->tree.snapshot()->Lookup("world", g_chains->leaf_a, LookupTime::Latest());
    Check(r.ok());
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations());
  if (state.thread_index() == 0) StopWriter(state);
}
void BM_ReadersWithWriter_Tf2(benchmark::State& state) {
  if (state.thread_index() == 0) StartWriter(false);
  for (auto _ : state) {
    Pose r;
    Check(g_chains->tf2.Lookup("world", g_chains->leaf_a, 0, &r));
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations());
  if (state.thread_index() == 0) StopWriter(state);
}

#define DEPTHS Arg(1)->Arg(4)->Arg(16)->Arg(64)
BENCHMARK(BM_Latest_LeafToRoot_FrameTree)->DEPTHS;
BENCHMARK(BM_Latest_LeafToRoot_FrameTreeById)->DEPTHS;
BENCHMARK(BM_Latest_LeafToRoot_Tf2)->DEPTHS;
BENCHMARK(BM_Latest_LeafToLeaf_FrameTree)->DEPTHS;
BENCHMARK(BM_Latest_LeafToLeaf_Tf2)->DEPTHS;
BENCHMARK(BM_LatestCommon_LeafToRoot_FrameTree)->DEPTHS;
BENCHMARK_TEMPLATE(BM_Interp_LeafToRoot_FrameTree, Interpolation::kScLerp)->DEPTHS;
BENCHMARK_TEMPLATE(BM_Interp_LeafToRoot_FrameTree, Interpolation::kSlerpLerp)->DEPTHS;
BENCHMARK(BM_Interp_LeafToRoot_Tf2)->DEPTHS;
BENCHMARK_TEMPLATE(BM_Interp_LeafToLeaf_FrameTree, Interpolation::kScLerp)->DEPTHS;
BENCHMARK_TEMPLATE(BM_Interp_LeafToLeaf_FrameTree, Interpolation::kSlerpLerp)->DEPTHS;
BENCHMARK(BM_Interp_LeafToLeaf_Tf2)->DEPTHS;
BENCHMARK(BM_TimeTravel_FrameTree)->DEPTHS;
BENCHMARK(BM_TimeTravel_Tf2)->DEPTHS;
BENCHMARK(BM_InsertOne_FrameTree);
BENCHMARK(BM_InsertOne_FrameTreeBuildBatch);
BENCHMARK(BM_InsertOne_Tf2);
BENCHMARK(BM_InsertOne_Tf2BuildMessage);
BENCHMARK(BM_InsertTick64_FrameTree);
BENCHMARK(BM_InsertTick64_Tf2);
BENCHMARK(BM_ReadersWithWriter_FrameTree)->Threads(1)->Threads(2)->UseRealTime();
BENCHMARK(BM_ReadersWithWriter_FrameTreeSnapshotEach)->Threads(1)->Threads(2)->UseRealTime();
BENCHMARK(BM_ReadersWithWriter_Tf2)->Threads(1)->Threads(2)->UseRealTime();

// ---- instruction counts ----

// The measured loop: callgrind collects only inside it (--toggle-collect='*CountedLoop*').
template <typename Fn>
__attribute__((noinline)) void CountedLoop(long n, Fn& fn) {
  for (long i = 0; i < n; ++i) fn();
}

template <typename Fn>
int Count(long n, Fn fn) {
  fn();  // warm up: first-use allocations are not part of the steady state
  CountedLoop(n, fn);
  return 0;
}

int RunCount(const std::string& workload, long n) {
  std::mt19937_64 rng(7);
  const Pose p = RandomPose(rng);
  const RigidTransform X = ToRigid(p);
  for (int depth : {16, 64}) {
    const std::string d = std::to_string(depth);
    if (workload == "latest" + d + "_frametree") {
      Chains c(depth);
      auto snap = c.tree.snapshot();
      return Count(n, [&] {
        auto r = snap->Lookup("world", c.leaf_a, LookupTime::Latest());
        Check(r.ok());
        benchmark::DoNotOptimize(r);
      });
    }
    if (workload == "latest" + d + "_tf2") {
      Chains c(depth);
      return Count(n, [&] {
        Pose r;
        Check(c.tf2.Lookup("world", c.leaf_a, 0, &r));
        benchmark::DoNotOptimize(r);
      });
    }
  }
  if (workload == "interp16_frametree") {
    Chains c(16);
    auto snap = c.tree.snapshot();
    return Count(n, [&] {
      auto r = snap->Lookup("world", c.leaf_a, LookupTime::At(kInterpTime));
      Check(r.ok());
      benchmark::DoNotOptimize(r);
    });
  }
  if (workload == "interp16_tf2") {
    Chains c(16);
    return Count(n, [&] {
      Pose r;
      Check(c.tf2.Lookup("world", c.leaf_a, kInterpTime, &r));
      benchmark::DoNotOptimize(r);
    });
  }
  TimeNs t = kT0 + kStamps * kStep;
  if (workload == "insert_one_frametree") {  // the loop of BM_InsertOne_FrameTree
    Chains c(16);
    PreparedSample prepared(c.leaf_a, Name('a', 15));
    return Count(n, [&] {
      Check(c.tree.CommitSample(prepared, PoseInput{t, X}).ok());
      t += 1'000'000;
    });
  }
  if (workload == "insert_one_frametree_build") {  // BM_InsertOne_FrameTreeBuildBatch
    Chains c(16);
    const std::string parent = Name('a', 15);
    return Count(n, [&] {
      Check(c.tree.Commit(OneSampleBatch(c.leaf_a, parent, t, X)).ok());
      t += 1'000'000;
    });
  }
  if (workload == "insert_one_tf2") {  // BM_InsertOne_Tf2
    Chains c(16);
    const int m = c.tf2.Prepare(Name('a', 15), c.leaf_a, p);
    return Count(n, [&] {
      Check(c.tf2.SetPrepared(m, t));
      t += 1'000'000;
    });
  }
  if (workload == "insert_one_tf2_build") {  // BM_InsertOne_Tf2BuildMessage
    Chains c(16);
    const std::string parent = Name('a', 15);
    return Count(n, [&] {
      Check(c.tf2.Set(parent, c.leaf_a, t, p));
      t += 1'000'000;
    });
  }
  if (workload == "insert_tick64_frametree") {  // BM_InsertTick64_FrameTree: one 64-op batch
    Chains c(64);
    return Count(n, [&] {
      Check(c.tree.Commit(TickBatch(64, t, X)).ok());
      t += 1'000'000;
    });
  }
  if (workload == "insert_tick64_tf2") {  // BM_InsertTick64_Tf2: 64 setTransform calls
    Chains c(64);
    std::vector<int> msgs;
    for (int i = 1; i <= 64; ++i) msgs.push_back(c.tf2.Prepare(Name('a', i - 1), Name('a', i), p));
    return Count(n, [&] {
      for (int m : msgs) Check(c.tf2.SetPrepared(m, t));
      t += 1'000'000;
    });
  }
  std::fprintf(stderr,
               "workloads: latest16_frametree latest16_tf2 latest64_frametree latest64_tf2 "
               "interp16_frametree interp16_tf2 insert_one_frametree insert_one_frametree_build "
               "insert_one_tf2 insert_one_tf2_build insert_tick64_frametree insert_tick64_tf2\n");
  return workload == "list" ? 0 : 2;
}

}  // namespace
}  // namespace frametree::tree_bench

int main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--memory") == 0) return frametree::tree_bench::RunMemory();
    if (std::strcmp(argv[i], "--count") == 0) {
      return frametree::tree_bench::RunCount(i + 1 < argc ? argv[i + 1] : "list",
                                             i + 2 < argc ? std::atol(argv[i + 2]) : 10000);
    }
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
