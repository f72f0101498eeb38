// What the etcd store's tests share: a replica (a store and the tree it feeds, wired as the
// server wires them), batch builders, a tree's contents for comparing replicas, and a fixture
// with one etcd member (default limits) per test suite and a prefix per test.
#ifndef FRAMETREE_TESTS_STORE_ETCD_REPLICA_H_
#define FRAMETREE_TESTS_STORE_ETCD_REPLICA_H_

#include <future>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "store/etcd_store.h"
#include "tests/store/etcd_process.h"

namespace frametree::testing {

using store::EtcdOptions;
using store::OpenEtcdStore;
using store::ReplicatedStore;

inline PutFrame StaticAt(std::string name, std::string parent, double x) {
  PutFrame p;
  p.name = std::move(name);
  p.parent = std::move(parent);
  p.kind = FrameKind::kStatic;
  p.poses.push_back(PoseInput{std::nullopt, RigidTransform::FromTranslation(Vector3(x, 0, 0))});
  return p;
}

inline WriteBatch BatchOf(std::vector<FrameOp> ops) {
  WriteBatch b;
  b.authority = "etcd-test";
  b.ops = std::move(ops);
  return b;
}

// One replica: a store on `prefix` and the tree it feeds, wired the way the server does it.
struct Replica {
  std::unique_ptr<ReplicatedStore> store;
  std::unique_ptr<FrameTree> tree;

  static std::unique_ptr<Replica> Open(EtcdOptions options) {
    auto r = std::make_unique<Replica>();
    auto store = OpenEtcdStore(options);
    EXPECT_TRUE(store.ok()) << store.status();
    if (!store.ok()) return nullptr;
    r->store = *std::move(store);
    auto state = r->store->Load();
    EXPECT_TRUE(state.ok()) << state.status();
    if (!state.ok()) return nullptr;
    if (state->revision == 0) {
      r->tree = std::make_unique<FrameTree>();
    } else {
      auto tree = FrameTree::Restore({}, state->revision, state->commit_time_ns, state->frames);
      EXPECT_TRUE(tree.ok()) << tree.status();
      if (!tree.ok()) return nullptr;
      r->tree = *std::move(tree);
    }
    EXPECT_TRUE(r->store->Start(r->tree.get(), 1'000'000, nullptr).ok());
    return r;
  }
  ~Replica() {
    if (store) store->Stop();
  }

  absl::StatusOr<std::shared_ptr<const ChangeEvent>> Write(WriteBatch batch) {
    std::promise<absl::StatusOr<std::shared_ptr<const ChangeEvent>>> p;
    auto f = p.get_future();
    store->Submit(
        std::move(batch), [&p](auto r) { p.set_value(std::move(r)); }, nullptr);
    return f.get();
  }
  bool AwaitRevision(int64_t rev, absl::Duration timeout = absl::Seconds(10)) {
    const absl::Time deadline = absl::Now() + timeout;
    while (tree->revision() < rev && absl::Now() < deadline) {
      tree->AwaitRevisionAfter(rev - 1, deadline);
    }
    return tree->revision() >= rev;
  }
  bool AwaitCaughtUp(absl::Duration timeout = absl::Seconds(10)) {
    const absl::Time deadline = absl::Now() + timeout;
    while (!store->caught_up() && absl::Now() < deadline) absl::SleepFor(absl::Milliseconds(10));
    return store->caught_up();
  }
};

// Frames and newest poses, for comparing replicas.
inline std::map<std::string, std::pair<std::string, double>> Contents(const FrameTree& tree) {
  std::map<std::string, std::pair<std::string, double>> out;
  auto snap = tree.snapshot();
  auto frames = snap->ListFrames();
  EXPECT_TRUE(frames.ok());
  for (const FrameRecord& r : *frames) {
    std::optional<Sample> s = snap->NewestSample(r.name);
    out[r.name] = {r.parent, s ? s->X_PC.translation().x : -1};
  }
  return out;
}

class EtcdStoreTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { etcd_ = new EtcdProcess(); }
  static void TearDownTestSuite() {
    delete etcd_;
    etcd_ = nullptr;
  }
  void SetUp() override { ASSERT_TRUE(etcd_->ready()) << "etcd did not start"; }

  EtcdOptions Options() {
    EtcdOptions o;
    o.endpoints = {etcd_->endpoint()};
    o.prefix = absl::StrCat(
        "/test-", ::testing::UnitTest::GetInstance()->current_test_info()->name(), "-", getpid());
    return o;
  }
  std::unique_ptr<etcdserverpb::KV::Stub> Kv() {
    return etcdserverpb::KV::NewStub(
        grpc::CreateChannel(etcd_->endpoint(), grpc::InsecureChannelCredentials()));
  }

  static inline EtcdProcess* etcd_ = nullptr;
};

}  // namespace frametree::testing

#endif  // FRAMETREE_TESTS_STORE_ETCD_REPLICA_H_
