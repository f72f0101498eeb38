// write_scale: what one small write costs on a big static tree, for callgrind instruction
// counts at 1e4 and 1e6 frames (a write must not cost more on a bigger tree).
//
//   write_scale N WORKLOAD K
//     builds "world" -> N/100 groups -> 100 leaves each (static), committed in batches of
//     10,000, then commits K single-frame writes of WORKLOAD inside CountedLoop:
//       update   a leaf's static pose replaced (cycling over the leaves)
//       create   a new leaf under a group
//       sample   a sample appended to one dynamic frame (created before the loop)
//   valgrind --tool=callgrind --instr-atstart=no --collect-atstart=no
//     --toggle-collect='*CountedLoop*' build/bench/write_scale 1000000 update 2000
//   then Ir / K is the instructions per write. Instrumentation starts after the tree is built
//   (valgrind/callgrind.h), so building a million frames runs at valgrind's uninstrumented
//   speed.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "absl/strings/str_cat.h"
#include "frametree/core/frame_tree.h"

#if __has_include(<valgrind/callgrind.h>)
#include <valgrind/callgrind.h>
#else
#define CALLGRIND_START_INSTRUMENTATION
#endif

namespace frametree {
namespace {

RigidTransform At(double x, double y) {
  return RigidTransform::FromRotationTranslation(Quaternion::Identity(), Vector3(x, y, 0));
}

PutFrame Static(std::string name, std::string parent, const RigidTransform& X_PC) {
  PutFrame p;
  p.name = std::move(name);
  p.parent = std::move(parent);
  p.kind = FrameKind::kStatic;
  if (!p.parent.empty()) p.poses.push_back(PoseInput{std::nullopt, X_PC});
  return p;
}

std::string Group(int g) { return absl::StrCat("g", g); }
std::string Leaf(int g, int l) { return absl::StrCat("g", g, "/l", l); }

void Commit(FrameTree& tree, WriteBatch batch) {
  auto e = tree.Commit(std::move(batch));
  if (!e.ok()) {
    std::fprintf(stderr, "commit failed: %s\n", e.status().ToString().c_str());
    std::exit(1);
  }
}

// "world" -> groups -> 100 leaves each, in batches of 10,000.
void Build(FrameTree& tree, int groups) {
  WriteBatch batch;
  const auto flush = [&](bool force) {
    if (batch.ops.size() >= 10000 || (force && !batch.ops.empty())) {
      Commit(tree, std::move(batch));
      batch = WriteBatch();
    }
  };
  batch.ops.push_back(Static("world", "", RigidTransform::Identity()));
  for (int g = 0; g < groups; ++g) {
    batch.ops.push_back(Static(Group(g), "world", At(g, 0)));
    flush(false);
  }
  for (int g = 0; g < groups; ++g) {
    for (int l = 0; l < 100; ++l) {
      batch.ops.push_back(Static(Leaf(g, l), Group(g), At(g, l)));
      flush(false);
    }
  }
  flush(true);
}

// The measured loop: callgrind collects only inside it (--toggle-collect='*CountedLoop*').
template <typename Fn>
__attribute__((noinline)) void CountedLoop(long n, Fn& fn) {
  for (long i = 0; i < n; ++i) fn(i);
}

int Run(int n, const std::string& workload, long k) {
  FrameTree tree;
  const int groups = n / 100;
  Build(tree, groups);
  long i0 = 0;
  const auto write = [&](long i) {
    const long j = i0 + i;
    WriteBatch b;
    if (workload == "update") {
      const int g = static_cast<int>(j % groups);
      const int l = static_cast<int>((j / groups) % 100);
      b.ops.push_back(Static(Leaf(g, l), Group(g), At(static_cast<double>(j), 1)));
    } else if (workload == "create") {
      const int g = static_cast<int>(j % groups);
      b.ops.push_back(Static(absl::StrCat("g", g, "/new", j), Group(g), At(1, 2)));
    } else {
      PutFrame p;
      p.name = "tracker";
      p.parent = "world";
      p.kind = FrameKind::kDynamic;
      p.poses.push_back(PoseInput{1'000'000'000 + j * 1'000'000, At(static_cast<double>(j), 0)});
      b.ops.push_back(std::move(p));
    }
    Commit(tree, std::move(b));
  };
  // Warm up (and the sample workload's frame): first-use allocations are not the steady state.
  for (long i = 0; i < 100; ++i) write(i);
  i0 = 100;
  CALLGRIND_START_INSTRUMENTATION;
  CountedLoop(k, write);
  std::printf(
      "%d frames, %ld %s writes, revision %lld, %lld retained, %lld bytes pinned\n",
      tree.snapshot()->frame_count(), k, workload.c_str(), static_cast<long long>(tree.revision()),
      static_cast<long long>(tree.retained_count()), static_cast<long long>(tree.retained_bytes()));
  return 0;
}

}  // namespace
}  // namespace frametree

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: write_scale N update|create|sample K\n");
    return 2;
  }
  const std::string workload = argv[2];
  if (workload != "update" && workload != "create" && workload != "sample") {
    std::fprintf(stderr, "unknown workload '%s'\n", argv[2]);
    return 2;
  }
  return frametree::Run(std::atoi(argv[1]), workload, std::atol(argv[3]));
}
