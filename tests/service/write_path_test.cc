// The durable write path: Submit only queues; one committer thread takes every queued job,
// stages them, makes them durable in one store Append, publishes, wakes the watchers and
// answers each caller itself.
#include "server/write_path.h"

#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <functional>
#include <future>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "frametree/v1/frametree.grpc.pb.h"
#include "gtest/gtest.h"
#include "server/service.h"
#include "store/sqlite_store.h"
#include "store/store.h"

namespace frametree::server {
namespace {

namespace v1 = ::frametree::v1;

using Result = absl::StatusOr<std::shared_ptr<const ChangeEvent>>;

WriteBatch PutStatic(const std::string& name, const std::string& parent, double x = 0) {
  PutFrame put;
  put.name = name;
  put.parent = parent;
  put.kind = FrameKind::kStatic;
  put.poses.push_back(PoseInput{std::nullopt, RigidTransform::FromRotationTranslation(
                                                  Quaternion::Identity(), Vector3(x, 0, 0))});
  WriteBatch batch;
  batch.authority = "test";
  batch.ops.push_back(std::move(put));
  return batch;
}

// A durable store that keeps nothing but the last revision it was given: Append can be held
// at a gate (to let writes queue behind the committer) and made to fail from a given call on.
class GateStore final : public store::Store {
 public:
  absl::StatusOr<store::PersistedState> Load() override { return store::PersistedState{}; }
  absl::Status Append(absl::Span<const std::shared_ptr<const Snapshot>> revisions) override {
    absl::MutexLock lock(&mu_);
    sizes_.push_back(static_cast<int>(revisions.size()));
    ++entered_;
    mu_.Await(absl::Condition(&open_));
    if (fail_from_ > 0 && static_cast<int>(sizes_.size()) >= fail_from_) {
      return absl::UnavailableError("test store: disk I/O error");
    }
    if (!revisions.empty()) last_ = revisions.back();
    return absl::OkStatus();
  }
  bool durable() const override { return true; }
  std::string Describe() const override { return "test"; }

  void SetOpen(bool open) {
    absl::MutexLock lock(&mu_);
    open_ = open;
  }
  void FailFrom(int call) {
    absl::MutexLock lock(&mu_);
    fail_from_ = call;
  }
  void AwaitEntered(int n) {
    absl::MutexLock lock(&mu_);
    want_ = n;
    mu_.Await(absl::Condition(this, &GateStore::Entered));
  }
  std::vector<int> sizes() {
    absl::MutexLock lock(&mu_);
    return sizes_;
  }
  // The newest revision stored (nullptr: none yet).
  std::shared_ptr<const Snapshot> last() {
    absl::MutexLock lock(&mu_);
    return last_;
  }

 private:
  bool Entered() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return entered_ >= want_; }

  absl::Mutex mu_;
  bool open_ ABSL_GUARDED_BY(mu_) = true;
  int fail_from_ ABSL_GUARDED_BY(mu_) = 0;
  int entered_ ABSL_GUARDED_BY(mu_) = 0;
  int want_ ABSL_GUARDED_BY(mu_) = 0;
  std::vector<int> sizes_ ABSL_GUARDED_BY(mu_);
  std::shared_ptr<const Snapshot> last_ ABSL_GUARDED_BY(mu_);
};

// A write submitted from inside a done callback (as gRPC's Finish may run a new call's handler
// inline) only queues: the committer answers it in its next group, after the callback that
// submitted it returned (no deadlock, no nested commit), on the committer thread.
TEST(WritePathTest, SubmitFromADoneCallbackIsAnsweredByTheCommittersNextGroup) {
  FrameTree tree;
  GateStore store;
  WritePath path(&tree, &store, 1000, [] {});
  std::atomic<int> depth{0};
  int nested_depth = -1;
  int64_t first = 0, second = 0;
  std::thread::id first_thread, second_thread;
  absl::Notification second_done;
  path.Submit(PutStatic("world", ""), [&](Result r) {
    ASSERT_TRUE(r.ok()) << r.status();
    first = (*r)->revision;
    first_thread = std::this_thread::get_id();
    ++depth;
    path.Submit(PutStatic("a", "world"), [&](Result r2) {
      EXPECT_TRUE(r2.ok()) << r2.status();
      if (r2.ok()) second = (*r2)->revision;
      nested_depth = depth.load();
      second_thread = std::this_thread::get_id();
      second_done.Notify();
    });
    EXPECT_FALSE(second_done.HasBeenNotified()) << "answered inside the callback that submitted it";
    --depth;
  });
  ASSERT_TRUE(second_done.WaitForNotificationWithTimeout(absl::Seconds(10)))
      << "the write submitted from a done callback was never answered";
  path.Flush();
  EXPECT_EQ(first, 1);
  EXPECT_EQ(second, 2);
  EXPECT_EQ(nested_depth, 0);
  EXPECT_NE(first_thread, std::this_thread::get_id()) << "answered on the submitting thread";
  EXPECT_EQ(second_thread, first_thread);  // both on the committer thread
  EXPECT_EQ(tree.revision(), 2);
  EXPECT_EQ(store.sizes(), (std::vector<int>{1, 1}));  // two groups: the second came later
}

// Submit never waits for the store: while the committer is held in Append, more writes (a big
// batch as well as a single frame) return at once, unanswered; they form its next group, in
// the order submitted, and are answered on the committer thread once the store returns.
TEST(WritePathTest, SubmitNeverBlocksItsCallerWhileTheStoreIsBlocked) {
  FrameTree tree;
  GateStore store;
  WritePath path(&tree, &store, 1000, [] {});
  store.SetOpen(false);
  WriteBatch big = PutStatic("world", "");
  for (int i = 0; i < 99; ++i) big.ops.push_back(PutStatic(absl::StrCat("c", i), "world").ops[0]);
  constexpr int kJobs = 3;
  std::vector<Result> results(kJobs, absl::UnknownError("not answered"));
  std::vector<std::thread::id> threads(kJobs);
  std::atomic<int> answered{0};
  auto done = [&](int i) {
    return [&, i](Result r) {
      results[i] = std::move(r);
      threads[i] = std::this_thread::get_id();
      ++answered;
    };
  };
  // The Submits run on threads of their own, which must return while the store is closed
  // (their futures outlive the checks: a blocked one is released by opening the store).
  std::vector<std::future<void>> submitted;
  auto submit_returns = [&](std::function<void()> submit) {
    submitted.push_back(std::async(std::launch::async, std::move(submit)));
    return submitted.back().wait_for(std::chrono::seconds(10)) == std::future_status::ready;
  };
  if (!submit_returns([&] { path.Submit(std::move(big), done(0)); })) {
    store.SetOpen(true);
    FAIL() << "Submit of a big batch waited for the store";
  }
  store.AwaitEntered(1);  // the committer holds the big batch in Append
  if (!submit_returns([&] {
        path.Submit(PutStatic("late", "world"), done(1));
        path.Submit(PutStatic("later", "late"), done(2));  // a child of the write before
      })) {
    store.SetOpen(true);
    FAIL() << "Submit waited for the store";
  }
  EXPECT_EQ(answered.load(), 0);
  EXPECT_EQ(tree.revision(), 0) << "published before it was durable";
  store.SetOpen(true);
  path.Flush();
  ASSERT_EQ(answered.load(), kJobs);
  for (int i = 0; i < kJobs; ++i) {
    ASSERT_TRUE(results[i].ok()) << i << ": " << results[i].status();
    EXPECT_EQ((*results[i])->revision, i + 1) << i;
    EXPECT_EQ(threads[i], threads[0]) << i;  // the committer (they came from two threads)
  }
  EXPECT_EQ(store.sizes(), (std::vector<int>{1, 2}));
  EXPECT_EQ(tree.revision(), 3);
  EXPECT_EQ(tree.snapshot()->frame_count(), 102);
}

// A store failure answers every job of the group with the store's error (a job the tree
// refused as well: it was judged against jobs that are now discarded) and leaves the tree as
// the store has it; once the store works again, so do writes, from the next revision on.
TEST(WritePathTest, StoreFailureAnswersTheWholeGroupAndLeavesTheTreeUnchanged) {
  FrameTree tree;
  GateStore store;
  WritePath path(&tree, &store, 1000, [] {});
  store.SetOpen(false);
  Result first_result = absl::UnknownError("not answered");
  path.Submit(PutStatic("world", ""), [&](Result r) { first_result = std::move(r); });
  store.AwaitEntered(1);  // the committer waits in Append with the first write
  store.FailFrom(2);
  constexpr int kQueued = 5;
  std::vector<Result> results(kQueued, absl::UnknownError("not answered"));
  std::atomic<int> answered{0};
  for (int i = 0; i < kQueued; ++i) {
    // The last one names an unknown parent: the tree refuses it.
    path.Submit(PutStatic(absl::StrCat("f", i), i + 1 == kQueued ? "nowhere" : "world"),
                [&, i](Result r) {
                  results[i] = std::move(r);
                  ++answered;
                });
  }
  EXPECT_EQ(answered.load(), 0);
  store.SetOpen(true);
  path.Flush();
  ASSERT_TRUE(first_result.ok()) << first_result.status();
  EXPECT_EQ((*first_result)->revision, 1);
  EXPECT_EQ(answered.load(), kQueued);
  for (int i = 0; i < kQueued; ++i) {
    EXPECT_EQ(results[i].status().code(), absl::StatusCode::kUnavailable)
        << i << ": " << results[i].status();
    EXPECT_NE(results[i].status().message().find("disk I/O error"), std::string::npos) << i;
  }
  EXPECT_EQ(store.sizes(), (std::vector<int>{1, kQueued - 1}));
  EXPECT_EQ(tree.revision(), 1);
  EXPECT_EQ(tree.snapshot()->frame_count(), 1);
  EXPECT_EQ(tree.staged_snapshot()->revision(), 1);
  EXPECT_FALSE(tree.staged_snapshot()->Contains("f0"));
  // The store works again: the next write succeeds, and a refused one gets the tree's reason.
  store.FailFrom(0);
  Result again, refused;
  path.Submit(PutStatic("f0", "world"), [&](Result r) { again = std::move(r); });
  path.Submit(PutStatic("g", "nowhere"), [&](Result r) { refused = std::move(r); });
  path.Flush();
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ((*again)->revision, 2);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().code(), absl::StatusCode::kUnavailable) << refused.status();
  EXPECT_NE(refused.status().message().find("nowhere"), std::string::npos) << refused.status();
  EXPECT_EQ(tree.revision(), 2);
  ASSERT_NE(store.last(), nullptr);
  EXPECT_EQ(store.last()->revision(), 2);
}

// The destructor drains the queue: writes still queued behind a blocked store when the write
// path is destroyed are all committed and answered before it returns.
TEST(WritePathTest, TheDestructorAnswersEverythingQueued) {
  FrameTree tree;
  GateStore store;
  auto path = std::make_unique<WritePath>(&tree, &store, 1000, [] {});
  store.SetOpen(false);
  constexpr int kJobs = 11;
  std::vector<int64_t> revisions(kJobs, 0);
  std::atomic<int> answered{0};
  for (int i = 0; i < kJobs; ++i) {
    path->Submit(PutStatic(i == 0 ? "world" : absl::StrCat("f", i), i == 0 ? "" : "world"),
                 [&, i](Result r) {
                   EXPECT_TRUE(r.ok()) << i << ": " << r.status();
                   if (r.ok()) revisions[i] = (*r)->revision;
                   ++answered;
                 });
    if (i == 0) store.AwaitEntered(1);  // the others queue behind the first
  }
  // The store opens a moment after the destructor started (the pause only lets it get to its
  // join first; were it late, the queue would drain all the same: it cannot fail wrongly).
  std::thread open([&] {
    absl::SleepFor(absl::Milliseconds(100));
    store.SetOpen(true);
  });
  path.reset();
  open.join();
  EXPECT_EQ(answered.load(), kJobs);
  for (int i = 0; i < kJobs; ++i) EXPECT_EQ(revisions[i], i + 1) << i;
  EXPECT_EQ(store.sizes(), (std::vector<int>{1, kJobs - 1}));
  EXPECT_EQ(tree.revision(), kJobs);
}

// Many threads submit at once on a SQLite store: every write is answered exactly once, with
// consecutive revisions without gap or repeat, several writes share a transaction, Flush()
// returns only once everything submitted before it is answered, and the destructor, called
// while writes are still queued, commits them; all of them are in the file when reopened.
TEST(WritePathTest, ConcurrentSubmittersOnSqliteAreAllAnsweredWithConsecutiveRevisions) {
  const std::string db =
      absl::StrCat(::testing::TempDir(), "/frametree-write-path-", getpid(), ".db");
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((db + suffix).c_str());
  auto opened = store::SqliteStore::Open(db);
  ASSERT_TRUE(opened.ok()) << opened.status();
  std::unique_ptr<store::SqliteStore> store = *std::move(opened);
  FrameTree tree;
  std::atomic<int> published{0};
  auto path = std::make_unique<WritePath>(&tree, store.get(), 100000, [&] { ++published; });
  {
    absl::Notification root;
    path->Submit(PutStatic("world", ""), [&](Result r) {
      EXPECT_TRUE(r.ok()) << r.status();
      root.Notify();
    });
    ASSERT_TRUE(root.WaitForNotificationWithTimeout(absl::Seconds(10)));
  }
  constexpr int kThreads = 8, kPerThread = 60, kTotal = kThreads * kPerThread;
  absl::Mutex mu;
  std::vector<int64_t> revisions;
  std::atomic<int> answered{0}, submitted{0}, failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < kPerThread; ++i) {
        path->Submit(PutStatic(absl::StrCat("t", t), "world", i), [&](Result r) {
          if (!r.ok()) {
            ++failures;
          } else {
            absl::MutexLock lock(&mu);
            revisions.push_back((*r)->revision);
          }
          ++answered;
        });
        ++submitted;
      }
    });
  }
  // Flush while the writes stream: everything submitted before it is answered when it returns.
  while (submitted.load() < kTotal / 4) std::this_thread::yield();
  const int before = submitted.load();
  path->Flush();
  EXPECT_GE(answered.load(), before);
  for (std::thread& t : threads) t.join();
  path.reset();  // commits what is still queued
  EXPECT_EQ(failures.load(), 0);
  ASSERT_EQ(answered.load(), kTotal);
  std::sort(revisions.begin(), revisions.end());
  ASSERT_EQ(revisions.size(), static_cast<size_t>(kTotal));
  for (size_t i = 0; i < revisions.size(); ++i) {
    ASSERT_EQ(revisions[i], static_cast<int64_t>(i) + 2);
  }
  EXPECT_EQ(tree.revision(), 1 + kTotal);
  EXPECT_LT(published.load(), 1 + kTotal) << "no two writes shared a transaction";
  store.reset();
  // Everything acknowledged is stored.
  auto reopened = store::SqliteStore::Open(db);
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  auto state = (*reopened)->Load();
  ASSERT_TRUE(state.ok()) << state.status();
  EXPECT_EQ(state->revision, 1 + kTotal);
  EXPECT_EQ(state->frames.size(), 1u + kThreads);
  reopened->reset();
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((db + suffix).c_str());
}

// The TTL sweeper's SubmitExpiry on a durable store is committed by the committer like a write:
// the expired frame is gone from the tree and from the stored revision once it is answered; a
// sweep that finds nothing to expire makes no revision and no store call.
TEST(WritePathTest, ExpiryIsCommittedDurablyByTheCommitter) {
  std::atomic<TimeNs> now{1'000'000'000'000};
  FrameTreeOptions options;
  options.clock = [&] { return now.load(); };
  FrameTree tree(options);
  GateStore store;
  WritePath path(&tree, &store, 1000, [] {});
  Result r;
  path.Submit(PutStatic("world", ""), [&](Result x) { r = std::move(x); });
  path.Flush();
  ASSERT_TRUE(r.ok()) << r.status();
  PutFrame dyn;
  dyn.name = "probe";
  dyn.parent = "world";
  dyn.kind = FrameKind::kDynamic;
  dyn.ttl_ns = 1'000'000'000;
  dyn.poses.push_back(PoseInput{now.load(), RigidTransform::Identity()});
  WriteBatch batch;
  batch.ops.push_back(std::move(dyn));
  path.Submit(std::move(batch), [&](Result x) { r = std::move(x); });
  path.Flush();
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_TRUE(store.last()->Contains("probe"));
  path.SubmitExpiry(now.load());  // not expired yet: nothing to do
  path.Flush();
  EXPECT_EQ(tree.revision(), 2);
  EXPECT_EQ(store.sizes(), (std::vector<int>{1, 1}));
  now += 2'000'000'000;
  path.SubmitExpiry(now.load());
  path.Flush();
  EXPECT_EQ(tree.revision(), 3);
  EXPECT_FALSE(tree.snapshot()->Contains("probe"));
  EXPECT_EQ(store.sizes(), (std::vector<int>{1, 1, 1}));
  EXPECT_EQ(store.last()->revision(), 3);
  EXPECT_FALSE(store.last()->Contains("probe"));
  EXPECT_TRUE(store.last()->Contains("world"));
}

// While the committer waits for the store with a write, gRPC answers other calls through a
// real channel: reads, at the stored revision (the staged write is not published), and a
// second write, which only queues; both writes are answered once the store returns.
TEST(WritePathTest, ReadsAreAnsweredThroughGrpcWhileTheStoreBlocksAWrite) {
  auto owned = std::make_unique<GateStore>();
  GateStore* store = owned.get();
  ServiceOptions service_options;
  service_options.ttl_sweep_interval = absl::ZeroDuration();
  auto service = FrameTreeService::Create({}, service_options, std::move(owned));
  ASSERT_TRUE(service.ok()) << service.status();
  int port = 0;
  grpc::ServerBuilder builder;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(service->get());
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  ASSERT_NE(server, nullptr);
  auto stub = [port](int connection) {
    grpc::ChannelArguments args;
    args.SetInt("frametree.test.connection", connection);  // a connection of its own
    return v1::FrameTree::NewStub(grpc::CreateCustomChannel(
        absl::StrCat("127.0.0.1:", port), grpc::InsecureChannelCredentials(), args));
  };
  auto put = [](v1::FrameTree::Stub* s, const std::string& name, const std::string& parent,
                int64_t* revision) {
    v1::PutFramesRequest request;
    v1::UpsertFrame* upsert = request.add_operations()->mutable_upsert();
    upsert->set_name(name);
    upsert->set_parent(parent);
    if (!parent.empty()) {
      upsert->set_kind(v1::FRAME_KIND_STATIC);
      auto* rt = upsert->mutable_pose()->mutable_rotation_translation();
      rt->mutable_rotation()->set_w(1);
      rt->mutable_translation()->set_x(1);
    }
    grpc::ClientContext context;
    context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(30)));
    context.set_wait_for_ready(true);  // a fresh channel: retry its connect attempt
    v1::PutFramesResponse response;
    grpc::Status status = s->PutFrames(&context, request, &response);
    *revision = response.revision();
    return status;
  };
  auto writer = stub(0), second_writer = stub(1), reader = stub(2);
  int64_t revision = 0;
  ASSERT_TRUE(put(writer.get(), "world", "", &revision).ok());
  EXPECT_EQ(revision, 1);
  store->SetOpen(false);
  int64_t first_revision = 0, second_revision = 0;
  grpc::Status first_status, second_status;
  std::thread first([&] { first_status = put(writer.get(), "a", "world", &first_revision); });
  store->AwaitEntered(2);  // the committer waits in Append with "a"
  std::thread second(
      [&] { second_status = put(second_writer.get(), "b", "world", &second_revision); });
  for (int i = 0; i < 20; ++i) {
    grpc::ClientContext context;
    context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(5)));
    context.set_wait_for_ready(true);
    v1::ListFramesResponse listed;
    ASSERT_TRUE(reader->ListFrames(&context, v1::ListFramesRequest(), &listed).ok()) << i;
    EXPECT_EQ(listed.revision(), 1);
    EXPECT_EQ(listed.frames_size(), 1);
  }
  EXPECT_EQ(store->sizes().size(), 2u);  // the second write is queued, not in a store call
  store->SetOpen(true);
  first.join();
  second.join();
  EXPECT_TRUE(first_status.ok()) << first_status.error_message();
  EXPECT_TRUE(second_status.ok()) << second_status.error_message();
  EXPECT_EQ(first_revision, 2);
  EXPECT_EQ(second_revision, 3);
  server->Shutdown();
  service->reset();
}

}  // namespace
}  // namespace frametree::server
