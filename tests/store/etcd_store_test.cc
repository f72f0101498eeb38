// The etcd store against a real etcd 3.4 member (started by the test on free loopback ports):
// the spec and byte encodings, two replicas in one process sharing a prefix (writes through
// both, compare-and-set across them, the guard key moved by someone else), a
// write whose Txn times out (resolved, never applied twice), and a replica whose watch is
// overtaken by compaction (reloads).
#include "store/etcd_store.h"

#include <fstream>
#include <future>
#include <map>
#include <sstream>
#include <thread>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "store/etcd_values.h"
#include "tests/store/etcd_process.h"
#include "tests/store/etcd_replica.h"
#include "tests/store/legacy_data.h"
#include "tests/testing/tcp_proxy.h"

namespace frametree::store {
namespace {

using frametree::testing::BatchOf;
using frametree::testing::Contents;
using frametree::testing::EtcdProcess;
using frametree::testing::EtcdStoreTest;
using frametree::testing::Replica;
using frametree::testing::StaticAt;

TEST(EtcdSpec, ParsesEndpointsAndPrefix) {
  auto o = ParseEtcdSpec("etcd://127.0.0.1:2379,10.0.0.2:2380/robots/a");
  ASSERT_TRUE(o.ok()) << o.status();
  EXPECT_EQ(o->endpoints, (std::vector<std::string>{"127.0.0.1:2379", "10.0.0.2:2380"}));
  EXPECT_EQ(o->prefix, "/robots/a");
  auto d = ParseEtcdSpec("etcd://localhost:2379");
  ASSERT_TRUE(d.ok());
  EXPECT_EQ(d->prefix, "/frametree");
}

TEST(EtcdSpec, RejectsBadSpecsNamingThePart) {
  for (const auto& [spec, part] : std::vector<std::pair<std::string, std::string>>{
           {"etcd:///p", "names no etcd endpoint"},
           {"etcd://host/p", "'host'"},
           {"etcd://h:0/p", "'h:0'"},
           {"etcd://h:99999/p", "'h:99999'"},
           {"etcd://h:1//", "empty key prefix"},
       }) {
    auto o = ParseEtcdSpec(spec);
    EXPECT_EQ(o.status().code(), absl::StatusCode::kInvalidArgument) << spec;
    EXPECT_NE(o.status().message().find(part), std::string::npos) << o.status();
  }
}

TEST(EtcdEncoding, BatchAndFrameValuesRoundTrip) {
  ChangeEvent e;
  e.commit_time_ns = 1234567;
  e.source = EventSource::kBatch;
  e.authority = "me";
  e.batch.authority = "me";
  PutFrame put = StaticAt("a", "world", 1.5);
  put.kind = FrameKind::kDynamic;
  put.poses.push_back(PoseInput{99, RigidTransform::FromTranslation(Vector3(0, 2, 0))});
  put.ttl_ns = 5;
  put.history = HistoryLimits{77, 8};
  e.batch.ops.push_back(put);
  e.batch.ops.push_back(MoveFrame{"a", RigidTransform::FromTranslation(Vector3(0, 0, 3)),
                                  MoveFrame::Side::kInFrame, 42});
  e.batch.ops.push_back(DeleteFrame{"b", true});
  auto g = DecodeGuardValue(EncodeBatchValue(e, "w1"));
  ASSERT_TRUE(g.ok()) << g.status();
  EXPECT_FALSE(g->fence);
  EXPECT_EQ(g->write_id, "w1");
  EXPECT_EQ(g->event.commit_time_ns, 1234567);
  ASSERT_EQ(g->event.batch.ops.size(), 3u);
  const auto& p = std::get<PutFrame>(g->event.batch.ops[0]);
  EXPECT_EQ(p.parent, "world");
  ASSERT_EQ(p.poses.size(), 2u);
  EXPECT_FALSE(p.poses[0].stamp_ns.has_value());
  EXPECT_EQ(p.poses[1].stamp_ns, 99);
  EXPECT_DOUBLE_EQ(p.poses[1].X_PC.translation().y, 2);
  EXPECT_EQ(p.ttl_ns, 5);
  EXPECT_EQ(p.history->window_ns, 77);
  EXPECT_EQ(std::get<MoveFrame>(g->event.batch.ops[1]).stamp_ns, 42);
  EXPECT_TRUE(std::get<DeleteFrame>(g->event.batch.ops[2]).recursive);

  auto f = DecodeGuardValue(EncodeFenceValue("w2", 41, 9));
  ASSERT_TRUE(f.ok());
  EXPECT_TRUE(f->fence);
  EXPECT_EQ(f->fence_tree_revision, 41);
  EXPECT_EQ(f->fence_commit_time_ns, 9);

  FrameRecord r;
  r.name = "a";
  r.parent = "world";
  r.kind = FrameKind::kDynamic;
  r.authority = "x";
  r.last_arrival_ns = 10;
  auto back = DecodeFrameValue(
      "a", EncodeFrameValue(r, Sample{7, RigidTransform::FromTranslation(Vector3(4, 0, 0))}));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->parent, "world");
  ASSERT_EQ(back->samples.size(), 1u);
  EXPECT_EQ(back->samples[0].stamp_ns, 7);

  std::string cut = EncodeBatchValue(e, "w1");
  cut.resize(cut.size() - 3);
  EXPECT_EQ(DecodeGuardValue(cut).status().code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(DecodeGuardValue("hello").status().code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(DecodeFrameValue("a", "R").status().code(), absl::StatusCode::kDataLoss);
}

TEST_F(EtcdStoreTest, UnreachableEtcdIsUnavailable) {
  EtcdOptions o;
  o.endpoints = {absl::StrCat("127.0.0.1:", frametree::testing::FreeLoopbackPort())};
  o.request_timeout = absl::Milliseconds(300);
  EXPECT_EQ(OpenEtcdStore(o).status().code(), absl::StatusCode::kUnavailable);
}

// Batches that only add samples take the frame tree's fast path (in-place appends); the frame
// keys they write must still carry each frame's newest sample, or a replica that loads the
// prefix later (a new one, or one reloading after compaction) starts from stale poses.
TEST_F(EtcdStoreTest, AReplicaStartedAfterSampleOnlyWritesLoadsTheNewestSamples) {
  auto a = Replica::Open(Options());
  ASSERT_TRUE(a);
  ASSERT_TRUE(a->Write(BatchOf({StaticAt("world", "", 0)})).ok());
  auto sample = [](double x, TimeNs stamp) {
    PutFrame f;
    f.name = "arm";
    f.parent = "world";
    f.kind = FrameKind::kDynamic;
    f.poses.push_back(PoseInput{stamp, RigidTransform::FromTranslation(Vector3(x, 0, 0))});
    return f;
  };
  ASSERT_TRUE(a->Write(BatchOf({sample(1, 1'000)})).ok());
  const int64_t fast_before = a->tree->fast_path_revisions();
  int64_t last = 0;
  for (int i = 2; i <= 5; ++i) {
    auto e = a->Write(BatchOf({sample(i, i * 1'000)}));
    ASSERT_TRUE(e.ok()) << e.status();
    last = (*e)->revision;
  }
  // The test is about the fast path: make sure it was taken.
  EXPECT_GT(a->tree->fast_path_revisions(), fast_before);
  EXPECT_EQ(Contents(*a->tree).at("arm").second, 5);
  auto b = Replica::Open(Options());
  ASSERT_TRUE(b);
  ASSERT_TRUE(b->AwaitRevision(last));
  EXPECT_EQ(Contents(*b->tree), Contents(*a->tree));
  auto record = b->tree->snapshot()->GetFrame("arm", /*with_samples=*/false);
  ASSERT_TRUE(record.ok()) << record.status();
  EXPECT_EQ(record->last_arrival_ns, a->tree->snapshot()->GetFrame("arm", false)->last_arrival_ns);
}

TEST_F(EtcdStoreTest, TwoReplicasWritingConcurrentlyConvergeWithoutInterleaving) {
  auto a = Replica::Open(Options());
  auto b = Replica::Open(Options());
  ASSERT_TRUE(a && b);
  ASSERT_TRUE(a->Write(BatchOf({StaticAt("world", "", 0)})).ok());
  constexpr int kBatches = 25;
  std::vector<int64_t> acked[2];
  auto writer = [&](Replica* r, int w) {
    for (int i = 0; i < kBatches; ++i) {
      std::vector<FrameOp> ops;
      for (const char* f : {"x", "y", "z"}) {
        ops.push_back(StaticAt(absl::StrCat("w", w, f), "world", w * 1000 + i));
      }
      auto e = r->Write(BatchOf(std::move(ops)));
      ASSERT_TRUE(e.ok()) << e.status();
      acked[w].push_back((*e)->revision);
      // Read-your-writes: the writing replica has applied it when the write returns.
      EXPECT_GE(r->tree->revision(), (*e)->revision);
    }
  };
  std::thread t0(writer, a.get(), 0), t1(writer, b.get(), 1);
  t0.join();
  t1.join();
  ASSERT_EQ(acked[0].size(), size_t{kBatches});
  ASSERT_EQ(acked[1].size(), size_t{kBatches});
  const int64_t last = std::max(acked[0].back(), acked[1].back());
  ASSERT_TRUE(a->AwaitRevision(last) && b->AwaitRevision(last));
  EXPECT_EQ(a->tree->revision(), b->tree->revision());
  EXPECT_EQ(Contents(*a->tree), Contents(*b->tree));
  EXPECT_EQ(Contents(*a->tree).at("w0x").second, kBatches - 1);
  EXPECT_EQ(Contents(*b->tree).at("w1z").second, 1000 + kBatches - 1);
  // Every acknowledged revision is distinct and increasing per writer; on each replica, every
  // revision's event is exactly one writer's whole batch.
  for (auto& v : acked) EXPECT_TRUE(std::is_sorted(v.begin(), v.end()));
  std::set<int64_t> all(acked[0].begin(), acked[0].end());
  all.insert(acked[1].begin(), acked[1].end());
  EXPECT_EQ(all.size(), 2u * kBatches);
  for (Replica* r : {a.get(), b.get()}) {
    for (int64_t rev : all) {
      auto snap = r->tree->SnapshotAt(rev);
      ASSERT_TRUE(snap.ok()) << snap.status();
      ASSERT_EQ((*snap)->revision(), rev);
      const ChangeEvent& e = *(*snap)->event();
      ASSERT_EQ(e.changes.size(), 3u);
      EXPECT_EQ(e.changes[0].frame.substr(0, 2), e.changes[2].frame.substr(0, 2));
    }
  }
}

TEST_F(EtcdStoreTest, CompareAndSetAcrossReplicas) {
  auto a = Replica::Open(Options());
  auto b = Replica::Open(Options());
  ASSERT_TRUE(a && b);
  auto first = a->Write(BatchOf({StaticAt("world", "", 0)}));
  ASSERT_TRUE(first.ok());
  const int64_t r = (*first)->revision;
  WriteBatch cas = BatchOf({StaticAt("p", "world", 1)});
  cas.expected_revision = r;
  auto second = b->Write(cas);  // b may not have applied r yet: it waits for it
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_GT((*second)->revision, r);
  auto stale = a->Write(cas);  // r is no longer the newest revision
  EXPECT_EQ(stale.status().code(), absl::StatusCode::kAborted) << stale.status();
  ASSERT_TRUE(a->AwaitRevision((*second)->revision));
  EXPECT_EQ(Contents(*a->tree), Contents(*b->tree));
}

TEST_F(EtcdStoreTest, GuardMovedBySomeoneElseIsRetriedOnTheNewerTree) {
  EtcdOptions o = Options();
  auto a = Replica::Open(o);
  ASSERT_TRUE(a);
  ASSERT_TRUE(a->Write(BatchOf({StaticAt("world", "", 0)})).ok());
  // Another writer's revision straight into etcd (as a replica elsewhere writes it: the batch
  // in the guard key, the frame's record beside it, in one Txn).
  ChangeEvent other;
  other.commit_time_ns = 1;
  other.batch.ops.push_back(StaticAt("foreign", "world", 7));
  {
    FrameRecord rec;
    rec.name = "foreign";
    rec.parent = "world";
    grpc::ClientContext ctx;
    etcdserverpb::TxnRequest txn;
    auto* guard = txn.add_success()->mutable_request_put();
    guard->set_key(o.prefix + "/guard");
    guard->set_value(EncodeBatchValue(other, "elsewhere:1"));
    auto* frame = txn.add_success()->mutable_request_put();
    frame->set_key(o.prefix + "/f/foreign");
    frame->set_value(
        EncodeFrameValue(rec, Sample{0, RigidTransform::FromTranslation(Vector3(7, 0, 0))}));
    etcdserverpb::TxnResponse resp;
    ASSERT_TRUE(Kv()->Txn(&ctx, txn, &resp).ok());
  }
  // Written right away: a's first Txn may lose the guard compare, then it catches up and
  // stages again on the tree that has 'foreign'.
  auto e = a->Write(BatchOf({StaticAt("mine", "foreign", 1)}));
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_TRUE(a->tree->snapshot()->Contains("foreign"));
  EXPECT_EQ(a->tree->snapshot()->GetFrame("mine")->parent, "foreign");
  // A fence (what a write's resolution leaves) moves the guard but is no tree revision: a
  // replica loading it starts at the last batch's revision, and writes go on.
  const int64_t tree_rev = a->tree->revision();
  {
    grpc::ClientContext ctx;
    etcdserverpb::PutRequest put;
    put.set_key(o.prefix + "/guard");
    put.set_value(EncodeFenceValue("elsewhere:2/fence", tree_rev, 5));
    etcdserverpb::PutResponse resp;
    ASSERT_TRUE(Kv()->Put(&ctx, put, &resp).ok());
  }
  auto c = Replica::Open(o);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->tree->revision(), tree_rev);
  EXPECT_EQ(Contents(*c->tree), Contents(*a->tree));
  auto next = c->Write(BatchOf({StaticAt("after-fence", "world", 2)}));
  ASSERT_TRUE(next.ok()) << next.status();
  ASSERT_TRUE(a->AwaitRevision((*next)->revision));
  EXPECT_EQ(Contents(*c->tree), Contents(*a->tree));
}

// Keys written by the previous release (frame records of format version 1, beside a guard
// batch; tests/store/testdata) load frame for frame, and writes go on on top of them.
TEST_F(EtcdStoreTest, KeysOfThePreviousReleaseLoadAndWritesGoOn) {
  EtcdOptions o = Options();
  std::ifstream in(frametree::testing::LegacyDataPath("etcd_values_v1.txt"));
  ASSERT_TRUE(in.good());
  etcdserverpb::TxnRequest txn;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream fields(line);
    std::string kind, name, hex;
    fields >> kind >> name >> hex;
    std::string key;
    if (kind == "frame" && name != "bare") key = o.prefix + "/f/" + name;
    if (kind == "batch") key = o.prefix + "/guard";
    if (key.empty()) continue;
    auto* put = txn.add_success()->mutable_request_put();
    put->set_key(key);
    put->set_value(absl::HexStringToBytes(hex));
  }
  ASSERT_EQ(txn.success_size(), 5);
  {
    grpc::ClientContext ctx;
    etcdserverpb::TxnResponse resp;
    ASSERT_TRUE(Kv()->Txn(&ctx, txn, &resp).ok());
  }
  auto a = Replica::Open(o);
  ASSERT_TRUE(a);
  auto frames = a->tree->snapshot()->ListFrames("", /*with_samples=*/true);
  ASSERT_TRUE(frames.ok()) << frames.status();
  const auto want = frametree::testing::LegacyFrames();
  ASSERT_EQ(frames->size(), want.size());
  for (size_t i = 0; i < want.size(); ++i) {
    frametree::testing::ExpectLegacyFrame((*frames)[i], want[i], /*with_modified=*/false);
  }
  // A write rewrites its frame's key in the current format; a replica loading both formats
  // side by side sees the same tree.
  auto e = a->Write(BatchOf({StaticAt("arm/cam", "idle", 9)}));
  ASSERT_TRUE(e.ok()) << e.status();
  auto b = Replica::Open(o);
  ASSERT_TRUE(b);
  EXPECT_EQ(Contents(*b->tree), Contents(*a->tree));
  EXPECT_EQ(b->tree->snapshot()->GetFrame("arm/cam")->parent, "idle");
  EXPECT_EQ(b->tree->snapshot()->GetFrame("arm")->ttl_ns, 5'000'000'000);
}

TEST_F(EtcdStoreTest, TimedOutWritesAreResolvedNeverAppliedTwice) {
  EtcdOptions o = Options();
  auto setup = Replica::Open(o);
  ASSERT_TRUE(setup);
  ASSERT_TRUE(
      setup->Write(BatchOf({StaticAt("world", "", 0), StaticAt("counter", "world", 0)})).ok());
  // Txns that give up after 1 ms: etcd (which fsyncs each commit) usually commits them after
  // the client stopped waiting, so the store must resolve each one against the guard.
  o.txn_timeout = absl::Milliseconds(1);
  auto r = Replica::Open(o);
  ASSERT_TRUE(r);
  ASSERT_TRUE(r->AwaitCaughtUp());
  constexpr int kWrites = 20;
  int ok = 0;
  for (int i = 0; i < kWrites; ++i) {
    MoveFrame m;
    m.name = "counter";
    m.delta = RigidTransform::FromTranslation(Vector3(1, 0, 0));
    auto e = r->Write(BatchOf({m}));
    if (e.ok()) ++ok;
    EXPECT_TRUE(e.ok() || absl::IsUnavailable(e.status())) << e.status();
  }
  EXPECT_EQ(ok, kWrites);
  ASSERT_TRUE(setup->AwaitRevision(r->tree->revision()));
  // Each move adds 1 to x: a write applied twice would show up here.
  EXPECT_EQ(Contents(*setup->tree).at("counter").second, ok);
  EXPECT_EQ(Contents(*r->tree).at("counter").second, ok);
}

TEST_F(EtcdStoreTest, AWriteLostInASilentPartitionIsFencedAndRetriedElsewhere) {
  // Endpoint 0 goes silent with the write's Txn in it: the Txn never reaches etcd. The store
  // fences the guard through endpoint 1 (proving the write can no longer commit), its follower
  // notices the silent endpoint (keepalive) and moves to endpoint 1, and the write is staged
  // again and committed there: applied exactly once.
  frametree::testing::TcpProxy proxy(etcd_->client_port());
  EtcdOptions o = Options();
  o.endpoints = {absl::StrCat("127.0.0.1:", proxy.port()), etcd_->endpoint()};
  o.txn_timeout = absl::Milliseconds(500);
  o.write_timeout = absl::Seconds(45);
  auto observer = Replica::Open(Options());
  auto r = Replica::Open(o);
  ASSERT_TRUE(observer && r);
  ASSERT_TRUE(r->Write(BatchOf({StaticAt("world", "", 0), StaticAt("counter", "world", 0)})).ok());
  const int64_t before = r->tree->revision();
  proxy.Freeze();
  MoveFrame m;
  m.name = "counter";
  m.delta = RigidTransform::FromTranslation(Vector3(1, 0, 0));
  auto e = r->Write(BatchOf({m}));
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_GT((*e)->revision, before);
  ASSERT_TRUE(observer->AwaitRevision((*e)->revision));
  proxy.Thaw();  // the frozen bytes (the first Txn) now reach etcd: its guard compare fails
  const absl::Time deadline = absl::Now() + absl::Seconds(20);
  bool drained = false;
  while (!(drained = proxy.Drained()) && absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(10));
  }
  ASSERT_TRUE(drained) << "the frozen bytes were not forwarded";
  auto again = r->Write(BatchOf({StaticAt("after", "world", 1)}));
  ASSERT_TRUE(again.ok()) << again.status();
  ASSERT_TRUE(observer->AwaitRevision((*again)->revision));
  EXPECT_EQ(Contents(*observer->tree).at("counter").second, 1);
  EXPECT_EQ(Contents(*r->tree), Contents(*observer->tree));
}

TEST_F(EtcdStoreTest, CompactionOvertakingAReplicaMakesItReload) {
  frametree::testing::TcpProxy proxy(etcd_->client_port());
  EtcdOptions via_proxy = Options();
  via_proxy.endpoints = {absl::StrCat("127.0.0.1:", proxy.port())};
  auto writer = Replica::Open(Options());
  auto slow = Replica::Open(via_proxy);
  ASSERT_TRUE(writer && slow);
  auto first = writer->Write(BatchOf({StaticAt("world", "", 0), StaticAt("gone", "world", 1)}));
  ASSERT_TRUE(first.ok());
  ASSERT_TRUE(slow->AwaitRevision((*first)->revision));
  // Cut the slow replica off, write, delete, and compact everything it has not seen.
  proxy.SetBackend(frametree::testing::FreeLoopbackPort());
  proxy.DropAll();
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> e;
  for (int i = 0; i < 5; ++i) {
    e = writer->Write(BatchOf({StaticAt("a", "world", i)}));
    ASSERT_TRUE(e.ok());
  }
  ASSERT_TRUE(writer->Write(BatchOf({DeleteFrame{"gone", false}})).ok());
  const int64_t last = writer->tree->revision();
  {
    grpc::ClientContext ctx;
    etcdserverpb::CompactionRequest req;
    req.set_revision(last);
    etcdserverpb::CompactionResponse resp;
    ASSERT_TRUE(Kv()->Compact(&ctx, req, &resp).ok());
  }
  EXPECT_EQ(slow->store->reloads(), 0);
  EXPECT_FALSE(slow->store->caught_up());
  proxy.SetBackend(etcd_->client_port());
  ASSERT_TRUE(slow->AwaitRevision(last, absl::Seconds(15)));
  EXPECT_EQ(slow->store->reloads(), 1);
  EXPECT_EQ(slow->tree->revision(), last);
  EXPECT_EQ(Contents(*slow->tree), Contents(*writer->tree));
  EXPECT_FALSE(slow->tree->snapshot()->Contains("gone"));
  // Nothing skipped silently: the change feed before the reload is gone, not patched over.
  EXPECT_EQ(slow->tree->ChangesSince((*first)->revision).status().code(),
            absl::StatusCode::kOutOfRange);
  EXPECT_TRUE(slow->AwaitCaughtUp());
  // And it follows again afterwards.
  auto after = writer->Write(BatchOf({StaticAt("b", "world", 9)}));
  ASSERT_TRUE(after.ok());
  ASSERT_TRUE(slow->AwaitRevision((*after)->revision));
  EXPECT_EQ(Contents(*slow->tree), Contents(*writer->tree));
}

}  // namespace
}  // namespace frametree::store
