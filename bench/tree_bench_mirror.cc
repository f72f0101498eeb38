// A Mirror's lookups beside the in-process FrameTree and tf2's BufferCore (tree_bench), and the
// unary Lookup RPC of the same server, one call in flight: the same two chains, loaded into an
// in-process server on loopback TCP, followed by a Mirror in this process.
#include <algorithm>
#include <memory>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "benchmark/benchmark.h"
#include "client/client.h"
#include "client/mirror.h"
#include "server/server.h"
#include "tree_bench_chains.h"

namespace frametree::tree_bench {
namespace {

struct MirroredChains {
  explicit MirroredChains(int depth) : chains(depth) {
    server::ServerOptions options;
    options.listen_address = "127.0.0.1:0";
    options.service.ttl_sweep_interval = absl::ZeroDuration();
    auto started = server::Server::Start(options);
    Check(started.ok());
    server = *std::move(started);
    auto connected = Client::Connect(absl::StrCat("127.0.0.1:", server->port()));
    Check(connected.ok());
    client = *std::move(connected);
    // The chains' frames, parents first, with their histories.
    auto records = chains.tree.snapshot()->ListFrames("", true);
    Check(records.ok());
    std::stable_sort(records->begin(), records->end(),
                     [](const FrameRecord& a, const FrameRecord& b) { return a.depth < b.depth; });
    WriteBatch batch;
    for (const FrameRecord& r : *records) {
      PutFrame put;
      put.name = r.name;
      put.parent = r.parent;
      put.kind = r.kind;
      for (const Sample& s : r.samples) put.poses.push_back(PoseInput{s.stamp_ns, s.X_PC});
      batch.ops.push_back(std::move(put));
    }
    auto written = client->PutFrames(batch);
    Check(written.ok());
    mirror = Mirror::Start(*client);
    Check(mirror->WaitForRevision(written->revision, absl::Now() + absl::Seconds(30)).ok());
  }
  ~MirroredChains() {
    mirror.reset();
    client.reset();
    server->Shutdown(absl::ZeroDuration());
  }

  Chains chains;
  std::unique_ptr<server::Server> server;
  std::unique_ptr<Client> client;
  std::unique_ptr<Mirror> mirror;
};

void BM_Latest_LeafToRoot_Mirror(benchmark::State& state) {
  MirroredChains m(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    auto r = m.mirror->Lookup("world", m.chains.leaf_a);
    Check(r.ok());
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations());
}

// One call in flight; the rate is of wall-clock time (the thread mostly waits).
void BM_Latest_LeafToRoot_UnaryLookup(benchmark::State& state) {
  MirroredChains m(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    auto r = m.client->Lookup("world", m.chains.leaf_a);
    Check(r.ok());
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations());
}

}  // namespace

BENCHMARK(BM_Latest_LeafToRoot_Mirror)->Arg(16);
BENCHMARK(BM_Latest_LeafToRoot_UnaryLookup)->Arg(16)->UseRealTime();

}  // namespace frametree::tree_bench
