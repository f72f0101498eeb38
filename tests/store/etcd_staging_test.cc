// Batches beyond one etcd transaction (store/etcd_staging.h) against a real etcd 3.4 member with
// its default limits (--max-txn-ops 128, --max-request-bytes 1.5 MiB): a 10,000-frame batch
// commits as one revision on every replica; a batch committed by a replica that died before
// folding it is read from its chunks and folded by whoever comes next; the chunks of a replica
// that died while staging are invisible and deleted once its lease ran out; an operation too big
// for any request is refused leaving nothing; a paged load merges frame keys and staged records.
#include "store/etcd_staging.h"

#include <thread>

#include "absl/strings/str_format.h"
#include "gtest/gtest.h"
#include "store/etcd_grpc.h"
#include "store/etcd_store.h"
#include "store/etcd_values.h"
#include "tests/store/etcd_replica.h"
#include "tests/testing/tcp_proxy.h"

namespace frametree::store {
namespace {

using frametree::testing::BatchOf;
using frametree::testing::Contents;
using frametree::testing::Replica;
using frametree::testing::StaticAt;

std::string FrameName(int i) { return absl::StrFormat("f%05d", i); }

std::vector<FrameOp> Frames(int from, int n, double x) {
  std::vector<FrameOp> ops;
  for (int i = from; i < from + n; ++i) ops.push_back(StaticAt(FrameName(i), "world", x + i));
  return ops;
}

// A staged batch built by hand, as a replica stages it: its ops and its frames' records.
struct HandBatch {
  ChangeEvent event;
  std::vector<StagedRecord> records;
};
HandBatch PutsOf(int from, int n, double x) {
  HandBatch b;
  b.event.commit_time_ns = 1'000;
  b.event.authority = b.event.batch.authority = "etcd-test";
  for (int i = from; i < from + n; ++i) {
    b.event.batch.ops.push_back(StaticAt(FrameName(i), "world", x + i));
    FrameRecord r;
    r.name = FrameName(i);
    r.parent = "world";
    r.kind = FrameKind::kStatic;
    r.authority = "etcd-test";
    b.records.push_back(StagedRecord{
        r.name,
        EncodeFrameValue(r, Sample{0, RigidTransform::FromTranslation(Vector3(x + i, 0, 0))})});
  }
  return b;
}

class EtcdStagingTest : public frametree::testing::EtcdStoreTest {
 protected:
  // A replica's staging machinery of its own, to leave a batch where a replica that died would.
  struct Stager {
    EtcdOptions options;
    etcd::Keys keys;
    etcd::Endpoints endpoints;
    etcd::Staging staging;
    explicit Stager(EtcdOptions o)
        : options(std::move(o)), keys(options.prefix), staging(options, keys, &endpoints) {
      auto channel = grpc::CreateChannel(options.endpoints[0], grpc::InsecureChannelCredentials());
      endpoints.names = options.endpoints;
      endpoints.kv.push_back(etcdserverpb::KV::NewStub(channel));
      endpoints.lease.push_back(etcdserverpb::Lease::NewStub(channel));
    }
  };

  // How many keys start with `prefix`.
  int64_t Count(const std::string& prefix) {
    grpc::ClientContext ctx;
    etcdserverpb::RangeRequest req;
    req.set_key(prefix);
    req.set_range_end(etcd::PrefixEnd(prefix));
    req.set_count_only(true);
    etcdserverpb::RangeResponse resp;
    EXPECT_TRUE(Kv()->Range(&ctx, req, &resp).ok());
    return resp.count();
  }
  int64_t StagingKeys(const EtcdOptions& o) {
    return Count(o.prefix + "/s/") + Count(o.prefix + "/st/") + Count(o.prefix + "/c/");
  }
  int64_t GuardRevision(const EtcdOptions& o) {
    grpc::ClientContext ctx;
    etcdserverpb::RangeRequest req;
    req.set_key(o.prefix + "/guard");
    etcdserverpb::RangeResponse resp;
    EXPECT_TRUE(Kv()->Range(&ctx, req, &resp).ok());
    return resp.kvs().empty() ? 0 : resp.kvs(0).mod_revision();
  }
  bool AwaitCount(const std::string& prefix, int64_t n, absl::Duration timeout) {
    const absl::Time deadline = absl::Now() + timeout;
    while (Count(prefix) != n && absl::Now() < deadline) absl::SleepFor(absl::Milliseconds(50));
    return Count(prefix) == n;
  }
  // Stages `b` and commits it on the current guard, then stops (no fold): revision, or 0.
  int64_t CommitWithoutFold(Stager& s, const HandBatch& b, const std::string& id) {
    auto staged = s.staging.Stage(id, b.event, b.records, absl::Now() + absl::Seconds(10));
    EXPECT_TRUE(staged.ok()) << staged.status();
    if (!staged.ok()) return 0;
    etcdserverpb::TxnRequest txn = s.staging.CommitTxn(
        *staged, EncodePointerValue(b.event, id + ":w", id, staged->op_chunks, staged->op_count),
        GuardRevision(s.options));
    grpc::ClientContext ctx;
    etcdserverpb::TxnResponse resp;
    EXPECT_TRUE(Kv()->Txn(&ctx, txn, &resp).ok());
    EXPECT_TRUE(resp.succeeded());
    return resp.succeeded() ? resp.header().revision() : 0;
  }
};

TEST(EtcdStagingEncoding, PointerChunksMarkerAndFoldedValuesRoundTrip) {
  HandBatch b = PutsOf(0, 3, 1);
  b.event.batch.ops.push_back(DeleteFrame{"gone", true});
  b.records.push_back(StagedRecord{"gone", std::nullopt});
  auto g = DecodeGuardValue(EncodePointerValue(b.event, "w:1", "id-1", 2, 4));
  ASSERT_TRUE(g.ok()) << g.status();
  EXPECT_TRUE(g->pointer);
  EXPECT_FALSE(g->fence);
  EXPECT_EQ(g->write_id, "w:1");
  EXPECT_EQ(g->batch_id, "id-1");
  EXPECT_EQ(g->op_chunks, 2);
  EXPECT_EQ(g->op_count, 4);
  EXPECT_EQ(g->event.commit_time_ns, 1'000);
  EXPECT_TRUE(g->event.batch.ops.empty());

  std::vector<FrameOp> ops;
  ASSERT_TRUE(DecodeOpChunk(EncodeOpChunk(b.event.batch.ops), &ops).ok());
  ASSERT_EQ(ops.size(), 4u);
  EXPECT_EQ(std::get<PutFrame>(ops[2]).name, FrameName(2));
  EXPECT_TRUE(std::get<DeleteFrame>(ops[3]).recursive);
  std::vector<StagedRecord> records;
  ASSERT_TRUE(DecodeRecordChunk(EncodeRecordChunk(b.records), &records).ok());
  ASSERT_EQ(records.size(), 4u);
  EXPECT_EQ(records[1].value, b.records[1].value);
  EXPECT_FALSE(records[3].value.has_value());
  auto m = DecodeCommitMarker(EncodeCommitMarker(CommitMarker{"id-1", 7}));
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->batch_id, "id-1");
  EXPECT_EQ(m->record_chunks, 7);

  // A folded frame value keeps the batch's revision; a plain one takes the key's.
  auto folded =
      DecodeFrameKeyValue(FrameName(1), EncodeFoldedFrameValue(42, *b.records[1].value), 99);
  ASSERT_TRUE(folded.ok()) << folded.status();
  EXPECT_EQ(folded->modified_revision, 42);
  EXPECT_EQ(folded->parent, "world");
  auto plain = DecodeFrameKeyValue(FrameName(1), *b.records[1].value, 99);
  ASSERT_TRUE(plain.ok());
  EXPECT_EQ(plain->modified_revision, 99);

  std::string cut = EncodeRecordChunk(b.records);
  cut.resize(cut.size() - 2);
  EXPECT_EQ(DecodeRecordChunk(cut, &records).code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(DecodeOpChunk("O", &ops).code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(DecodeCommitMarker("M").status().code(), absl::StatusCode::kDataLoss);
}

TEST_F(EtcdStagingTest, TenThousandFramesCommitAsOneRevisionOnEveryReplica) {
  EtcdOptions o = Options();
  auto a = Replica::Open(o);
  auto b = Replica::Open(o);
  ASSERT_TRUE(a && b);
  ASSERT_TRUE(a->Write(BatchOf({StaticAt("world", "", 0)})).ok());
  auto e = a->Write(BatchOf(Frames(0, 10'000, 0)));
  ASSERT_TRUE(e.ok()) << e.status();
  const int64_t rev = (*e)->revision;
  ASSERT_EQ((*e)->changes.size(), 10'000u);
  ASSERT_TRUE(b->AwaitRevision(rev));
  // One revision holds the whole batch on the other replica; the one before holds none of it.
  auto at = b->tree->SnapshotAt(rev);
  ASSERT_TRUE(at.ok()) << at.status();
  EXPECT_EQ((*at)->revision(), rev);
  EXPECT_EQ((*at)->event()->changes.size(), 10'000u);
  auto before = b->tree->SnapshotAt(rev - 1);
  ASSERT_TRUE(before.ok());
  EXPECT_FALSE((*before)->Contains(FrameName(0)));
  EXPECT_FALSE((*before)->Contains(FrameName(9'999)));
  EXPECT_EQ(Contents(*a->tree), Contents(*b->tree));
  // Folded and cleaned up right after the write returned: only frame keys are left.
  ASSERT_TRUE(AwaitCount(o.prefix + "/c/", 0, absl::Seconds(20)));
  EXPECT_EQ(StagingKeys(o), 0);
  EXPECT_EQ(Count(o.prefix + "/f/"), 10'001);
  // A replica loading the folded keys gets the same tree, each frame at the batch's revision.
  auto c = Replica::Open(o);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->tree->revision(), rev);
  EXPECT_EQ(Contents(*c->tree), Contents(*a->tree));
  EXPECT_EQ(c->tree->snapshot()->GetFrame(FrameName(4'321))->modified_revision, rev);

  // A second big batch through the other replica: deletes, re-puts and new frames.
  std::vector<FrameOp> mixed;
  for (int i = 0; i < 300; ++i) mixed.push_back(DeleteFrame{FrameName(i), false});
  for (FrameOp& op : Frames(300, 300, 1'000'000)) mixed.push_back(std::move(op));
  for (FrameOp& op : Frames(10'000, 300, 0)) mixed.push_back(std::move(op));
  auto m = b->Write(BatchOf(mixed));
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_TRUE(a->AwaitRevision((*m)->revision) && c->AwaitRevision((*m)->revision));
  EXPECT_FALSE(a->tree->snapshot()->Contains(FrameName(0)));
  EXPECT_EQ(Contents(*a->tree).at(FrameName(300)).second, 1'000'300);
  EXPECT_EQ(Contents(*a->tree), Contents(*b->tree));
  EXPECT_EQ(Contents(*c->tree), Contents(*b->tree));
  ASSERT_TRUE(AwaitCount(o.prefix + "/c/", 0, absl::Seconds(20)));
  auto d = Replica::Open(o);
  ASSERT_TRUE(d);
  EXPECT_EQ(Contents(*d->tree), Contents(*b->tree));
  EXPECT_EQ(StagingKeys(o), 0);
}

TEST_F(EtcdStagingTest, ABatchCommittedByAReplicaThatDiedBeforeFoldingIsLoadedAndFolded) {
  EtcdOptions o = Options();
  auto a = Replica::Open(o);
  ASSERT_TRUE(a);
  ASSERT_TRUE(a->Write(BatchOf({StaticAt("world", "", 0)})).ok());
  Stager dead(o);
  // Committed, never folded: the frames are only in the chunks.
  const int64_t rev = CommitWithoutFold(dead, PutsOf(0, 500, 0), "dead-1");
  ASSERT_GT(rev, 0);
  EXPECT_EQ(Count(o.prefix + "/c/"), 1);
  EXPECT_EQ(Count(o.prefix + "/f/"), 1);
  // A following replica replays it from the op chunks.
  ASSERT_TRUE(a->AwaitRevision(rev));
  EXPECT_EQ(a->tree->snapshot()->event()->changes.size(), 500u);
  // A replica that starts now loads it from the record chunks (in small pages, so the staged
  // records fall between pages of frame keys).
  EtcdOptions paged = o;
  paged.load_page_keys = 7;
  auto c = Replica::Open(paged);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->tree->revision(), rev);
  EXPECT_EQ(Contents(*c->tree), Contents(*a->tree));
  EXPECT_EQ(c->tree->snapshot()->GetFrame(FrameName(17))->modified_revision, rev);
  // Its housekeeping (at start) folds the batch.
  ASSERT_TRUE(AwaitCount(o.prefix + "/c/", 0, absl::Seconds(20)));
  EXPECT_EQ(StagingKeys(o), 0);
  EXPECT_EQ(Count(o.prefix + "/f/"), 501);

  // Again, and this time a write comes first (no housekeeping is due for stage_ttl): it may
  // not commit on top of an unfolded batch, so it folds it and then commits, and the frame it
  // moves keeps its new pose (the fold cannot overwrite it afterwards).
  const int64_t rev2 = CommitWithoutFold(dead, PutsOf(500, 500, 0), "dead-2");
  ASSERT_GT(rev2, 0);
  ASSERT_TRUE(a->AwaitRevision(rev2));
  auto w = a->Write(BatchOf({StaticAt(FrameName(600), "world", -5)}));
  ASSERT_TRUE(w.ok()) << w.status();
  EXPECT_GT((*w)->revision, rev2);
  EXPECT_EQ(StagingKeys(o), 0);
  ASSERT_TRUE(c->AwaitRevision((*w)->revision));
  auto d = Replica::Open(o);
  ASSERT_TRUE(d);
  EXPECT_EQ(Contents(*d->tree).at(FrameName(600)).second, -5);
  EXPECT_EQ(Contents(*d->tree), Contents(*a->tree));
  EXPECT_EQ(Contents(*c->tree), Contents(*a->tree));
  EXPECT_EQ(d->tree->snapshot()->GetFrame(FrameName(999))->modified_revision, rev2);
}

TEST_F(EtcdStagingTest, ChunksOfAReplicaThatDiedWhileStagingAreInvisibleThenDeleted) {
  EtcdOptions o = Options();
  o.stage_ttl = absl::Seconds(2);  // the lease, and how often housekeeping runs
  auto a = Replica::Open(o);
  ASSERT_TRUE(a);
  ASSERT_TRUE(a->Write(BatchOf({StaticAt("world", "", 0)})).ok());
  const int64_t before = a->tree->revision();
  Stager dead(o);
  HandBatch batch = PutsOf(0, 2'000, 0);
  auto staged =
      dead.staging.Stage("dead-1", batch.event, batch.records, absl::Now() + absl::Seconds(10));
  ASSERT_TRUE(staged.ok()) << staged.status();
  ASSERT_GE(staged->op_chunks + staged->record_chunks, 2);
  EXPECT_EQ(Count(o.prefix + "/s/"), staged->op_chunks + staged->record_chunks);
  // While its lease lives, housekeeping leaves the chunks alone (the stager may still commit).
  ASSERT_TRUE(dead.staging.Housekeep(absl::Now() + absl::Seconds(5)).ok());
  EXPECT_EQ(Count(o.prefix + "/s/"), staged->op_chunks + staged->record_chunks);
  // Invisible to every reader.
  EXPECT_EQ(a->tree->revision(), before);
  auto c = Replica::Open(o);
  ASSERT_TRUE(c);
  EXPECT_EQ(Contents(*c->tree), Contents(*a->tree));
  EXPECT_FALSE(c->tree->snapshot()->Contains(FrameName(0)));
  // The stager dies: the lease runs out, and housekeeping deletes its chunks.
  ASSERT_TRUE(AwaitCount(o.prefix + "/s/", 0, absl::Seconds(30)));
  EXPECT_EQ(Count(o.prefix + "/st/"), 0);
  // Its commit, had it come late, fails: the lease is gone.
  {
    etcdserverpb::TxnRequest txn = dead.staging.CommitTxn(
        *staged,
        EncodePointerValue(batch.event, "dead:w", "dead-1", staged->op_chunks, staged->op_count),
        GuardRevision(o));
    grpc::ClientContext ctx;
    etcdserverpb::TxnResponse resp;
    ASSERT_TRUE(Kv()->Txn(&ctx, txn, &resp).ok());
    EXPECT_FALSE(resp.succeeded());
  }
  EXPECT_EQ(a->tree->revision(), before);
  EXPECT_EQ(StagingKeys(o), 0);
  // And writes go on.
  auto e = a->Write(BatchOf(Frames(0, 200, 0)));
  ASSERT_TRUE(e.ok()) << e.status();
  ASSERT_TRUE(c->AwaitRevision((*e)->revision));
  EXPECT_EQ(Contents(*c->tree), Contents(*a->tree));
}

TEST_F(EtcdStagingTest, AnOperationTooBigForAnyRequestIsRefusedAndLeavesNothing) {
  EtcdOptions o = Options();
  auto a = Replica::Open(o);
  ASSERT_TRUE(a);
  ASSERT_TRUE(a->Write(BatchOf({StaticAt("world", "", 0)})).ok());
  const auto dynamic = [](std::string name, int poses) {
    PutFrame p;
    p.name = std::move(name);
    p.parent = "world";
    p.kind = FrameKind::kDynamic;
    for (int i = 0; i < poses; ++i) {
      p.poses.push_back(PoseInput{1'000'000'000 + i, RigidTransform::Identity()});
    }
    return p;
  };
  // 2.2 MB of poses over 30 frames: more than one request, staged.
  std::vector<FrameOp> big;
  for (int f = 0; f < 30; ++f) big.push_back(dynamic(absl::StrCat("d", f), 1'000));
  auto ok = a->Write(BatchOf(big));
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_TRUE(a->tree->snapshot()->Contains("d29"));
  // One frame's operation of 1.8 MB (its history keeps every pose): no request can hold it.
  const int64_t before = a->tree->revision();
  PutFrame huge = dynamic("huge", 25'000);
  huge.history = HistoryLimits{kDefaultHistoryWindowNs, 30'000};
  auto refused = a->Write(BatchOf({StaticAt("small", "world", 1), huge}));
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kResourceExhausted) << refused.status();
  EXPECT_NE(refused.status().message().find("frame 'huge'"), std::string::npos) << refused.status();
  EXPECT_NE(refused.status().message().find("--max-request-bytes"), std::string::npos);
  EXPECT_EQ(a->tree->revision(), before);
  EXPECT_FALSE(a->tree->snapshot()->Contains("small"));
  EXPECT_EQ(StagingKeys(o), 0);
}

// A replica cut off while a batch is staged, committed and folded replays it afterwards from
// the chunks as they were at its revision (since deleted), as one revision, without a reload.
TEST_F(EtcdStagingTest, AReplicaCutOffDuringTheFoldReplaysTheBatchFromItsRevision) {
  frametree::testing::TcpProxy proxy(etcd_->client_port());
  EtcdOptions o = Options();
  EtcdOptions via_proxy = o;
  via_proxy.endpoints = {absl::StrCat("127.0.0.1:", proxy.port())};
  auto writer = Replica::Open(o);
  auto slow = Replica::Open(via_proxy);
  ASSERT_TRUE(writer && slow);
  auto first = writer->Write(BatchOf({StaticAt("world", "", 0)}));
  ASSERT_TRUE(first.ok());
  ASSERT_TRUE(slow->AwaitRevision((*first)->revision));
  proxy.SetBackend(frametree::testing::FreeLoopbackPort());
  proxy.DropAll();
  auto e = writer->Write(BatchOf(Frames(0, 1'000, 0)));
  ASSERT_TRUE(e.ok()) << e.status();
  ASSERT_TRUE(AwaitCount(o.prefix + "/s/", 0, absl::Seconds(20)));  // folded, chunks deleted
  proxy.SetBackend(etcd_->client_port());
  ASSERT_TRUE(slow->AwaitRevision((*e)->revision, absl::Seconds(20)));
  EXPECT_EQ(slow->store->reloads(), 0);
  auto at = slow->tree->SnapshotAt((*e)->revision);
  ASSERT_TRUE(at.ok()) << at.status();
  ASSERT_NE((*at)->event(), nullptr);
  EXPECT_EQ((*at)->event()->changes.size(), 1'000u);
  EXPECT_EQ(Contents(*slow->tree), Contents(*writer->tree));
}

// A replica starts on a big tree: 2e4 frames here (CI); 1e5 is measured by hand.
TEST_F(EtcdStagingTest, AReplicaStartsOnTwentyThousandFramesLoadedInPages) {
  EtcdOptions o = Options();
  auto a = Replica::Open(o);
  ASSERT_TRUE(a);
  ASSERT_TRUE(a->Write(BatchOf({StaticAt("world", "", 0)})).ok());
  ASSERT_TRUE(a->Write(BatchOf(Frames(0, 10'000, 0))).ok());
  auto last = a->Write(BatchOf(Frames(10'000, 10'000, 0)));
  ASSERT_TRUE(last.ok()) << last.status();
  ASSERT_TRUE(AwaitCount(o.prefix + "/c/", 0, absl::Seconds(20)));
  EXPECT_EQ(Count(o.prefix + "/f/"), 20'001);
  EtcdOptions paged = o;
  paged.load_page_keys = 5'000;  // 5 pages (the default takes it in one)
  auto b = Replica::Open(paged);
  ASSERT_TRUE(b);
  EXPECT_EQ(b->tree->revision(), (*last)->revision);
  EXPECT_EQ(b->tree->snapshot()->frame_count(), 20'001);
  EXPECT_EQ(Contents(*b->tree), Contents(*a->tree));
  ASSERT_TRUE(b->AwaitCaughtUp());
}

}  // namespace
}  // namespace frametree::store
