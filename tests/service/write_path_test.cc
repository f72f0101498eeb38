// The durable write path, leader/follower group commit: a Submit that finds no one committing
// and at most 64 frame operations queued leads (its own thread commits groups, answering every
// job, until the queue is empty, then returns); a bigger queue, and every TTL sweep, is handed
// to the committer thread, which commits until the queue is empty. While anyone commits, other
// Submits (and Submits made inside a done callback) only queue and form the next group, in
// submit order. Each group is staged on the tree, made durable in one store Append, published,
// and answered.
//
// Every wait here is bounded (10 s), so that a broken write path fails a test instead of
// hanging it; an Opener opens the GateStore before the test's threads and the write path are
// torn down, so that a test that failed half-way still ends.
#include "server/write_path.h"

#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <climits>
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
#include "tests/service/write_path_test_util.h"

namespace frametree::server {
namespace {

namespace v1 = ::frametree::v1;

using write_path_testing::Answers;
using write_path_testing::GateStore;
using write_path_testing::Opener;
using write_path_testing::PutMany;
using write_path_testing::PutStatic;
using write_path_testing::Result;
using write_path_testing::ReturnsSoon;
using write_path_testing::Spawn;
using write_path_testing::WorldAnd;

// A small job submitted while no one commits is committed and answered on the submitting
// thread before Submit returns: one frame, and a batch of exactly 64 frames (the most a leader
// commits itself).
TEST(WritePathTest, ASmallJobSubmittedWhenIdleIsAnsweredOnTheSubmittingThread) {
  FrameTree tree;
  GateStore store;
  Answers answers(2);
  WritePath path(&tree, &store, 1000, [] {});
  path.Submit(PutStatic("world", ""), answers.For(0));
  ASSERT_EQ(answers.count(), 1) << "Submit returned before its job was answered";
  EXPECT_EQ(answers.thread(0), std::this_thread::get_id()) << "not answered on its own thread";
  EXPECT_EQ(answers.revision(0), 1);
  path.Submit(PutMany("f", "world", 64), answers.For(1));
  ASSERT_EQ(answers.count(), 2) << "a batch of 64 frames was not committed by its submitter";
  EXPECT_EQ(answers.thread(1), std::this_thread::get_id());
  EXPECT_EQ(answers.revision(1), 2);
  EXPECT_EQ(store.sizes(), (std::vector<int>{1, 1}));
  EXPECT_EQ(store.threads(),
            (std::vector<std::thread::id>{std::this_thread::get_id(), std::this_thread::get_id()}));
  EXPECT_EQ(tree.snapshot()->frame_count(), 65);
}

// A big job (more than 64 frame operations) is never committed on the submitting thread: its
// Submit returns while the store is closed, the store is called from another thread (the
// committer), and the answer comes from that thread once the store opens.
TEST(WritePathTest, ABigJobIsCommittedByTheCommitterWhileItsSubmitReturns) {
  FrameTree tree;
  GateStore store;
  Answers answers(1);
  WritePath path(&tree, &store, 1000, [] {});
  store.SetOpen(false);
  std::thread::id submitter;
  std::vector<std::future<void>> submitted;
  Opener opener(&store);
  submitted.push_back(Spawn([&] { path.Submit(WorldAnd(64), answers.For(0)); }, &submitter));
  ASSERT_TRUE(ReturnsSoon(submitted[0])) << "Submit of a batch of 65 frames waited for the store";
  ASSERT_TRUE(store.AwaitEntered(1));
  EXPECT_EQ(answers.count(), 0);
  EXPECT_EQ(tree.revision(), 0) << "published before it was durable";
  store.SetOpen(true);
  ASSERT_TRUE(answers.AwaitCount(1));
  EXPECT_EQ(answers.revision(0), 1);
  EXPECT_NE(answers.thread(0), submitter) << "committed on the submitting thread";
  EXPECT_NE(answers.thread(0), std::this_thread::get_id());
  EXPECT_EQ(store.threads(), (std::vector<std::thread::id>{answers.thread(0)}));
  EXPECT_EQ(tree.snapshot()->frame_count(), 65);
}

// While a leader waits in the store, other Submits, small and big, return at once, unanswered;
// they form the next group, in the order submitted. When the store returns, the leader answers
// its own job, finds more than 64 operations queued and hands them to the committer, which
// answers them with the next revisions.
TEST(WritePathTest, SubmitsWhileALeaderWaitsInTheStoreOnlyQueue) {
  FrameTree tree;
  GateStore store;
  constexpr int kJobs = 4;
  Answers answers(kJobs);
  WritePath path(&tree, &store, 1000, [] {});
  store.SetOpen(false);
  std::thread::id leader, submitter;
  std::vector<std::future<void>> submitted;
  Opener opener(&store);
  submitted.push_back(Spawn([&] { path.Submit(PutStatic("world", ""), answers.For(0)); }, &leader));
  ASSERT_TRUE(store.AwaitEntered(1));  // the leader holds "world" in Append
  EXPECT_EQ(store.threads()[0], leader);
  submitted.push_back(Spawn(
      [&] {
        path.Submit(PutStatic("late", "world"), answers.For(1));
        path.Submit(PutMany("c", "world", 100), answers.For(2));
        path.Submit(PutStatic("later", "late"), answers.For(3));  // a child of the write before
      },
      &submitter));
  ASSERT_TRUE(ReturnsSoon(submitted[1])) << "a Submit waited for the leader's store call";
  EXPECT_EQ(submitted[0].wait_for(std::chrono::seconds(0)), std::future_status::timeout)
      << "the leader returned while its job was in the store";
  EXPECT_EQ(answers.count(), 0);
  EXPECT_EQ(store.sizes(), (std::vector<int>{1}));
  EXPECT_EQ(tree.revision(), 0) << "published before it was durable";
  store.SetOpen(true);
  ASSERT_TRUE(ReturnsSoon(submitted[0]));
  ASSERT_TRUE(answers.AwaitCount(kJobs));
  EXPECT_EQ(answers.order(), (std::vector<int>{0, 1, 2, 3}));
  for (int i = 0; i < kJobs; ++i) {
    ASSERT_TRUE(answers.result(i).ok()) << i << ": " << answers.result(i).status();
    EXPECT_EQ(answers.revision(i), i + 1) << i;
  }
  EXPECT_EQ(answers.thread(0), leader);
  for (int i = 1; i < kJobs; ++i) {
    EXPECT_EQ(answers.thread(i), answers.thread(1)) << i;  // one group, one committer
  }
  EXPECT_NE(answers.thread(1), leader) << "the leader committed 102 queued operations itself";
  EXPECT_NE(answers.thread(1), submitter);
  EXPECT_EQ(store.sizes(), (std::vector<int>{1, 3}));
  EXPECT_EQ(tree.revision(), 4);
  EXPECT_EQ(tree.snapshot()->frame_count(), 103);
}

// A leader that finds more than 64 operations queued hands them to the committer thread: the
// leader's Submit returns while the store still holds the big group, which is committed and
// answered on a thread that is neither the leader's nor the big job's submitter's.
TEST(WritePathTest, ALeaderHandsABigQueueToTheCommitter) {
  FrameTree tree;
  GateStore store;
  Answers answers(2);
  WritePath path(&tree, &store, 1000, [] {});
  store.Allow(0);
  std::thread::id leader, submitter;
  std::vector<std::future<void>> submitted;
  Opener opener(&store);
  submitted.push_back(Spawn([&] { path.Submit(PutStatic("world", ""), answers.For(0)); }, &leader));
  ASSERT_TRUE(store.AwaitEntered(1));
  submitted.push_back(
      Spawn([&] { path.Submit(PutMany("c", "world", 65), answers.For(1)); }, &submitter));
  ASSERT_TRUE(ReturnsSoon(submitted[1])) << "the big job's Submit waited for the leader";
  store.Allow(1);  // the leader's group returns; the big group's Append waits
  ASSERT_TRUE(store.AwaitEntered(2));
  ASSERT_TRUE(ReturnsSoon(submitted[0])) << "the leader committed the big group itself";
  ASSERT_TRUE(answers.AwaitCount(1));
  EXPECT_EQ(answers.thread(0), leader);
  EXPECT_EQ(answers.revision(0), 1);
  const std::thread::id committer = store.threads()[1];
  EXPECT_NE(committer, leader);
  EXPECT_NE(committer, submitter);
  EXPECT_NE(committer, std::this_thread::get_id());
  EXPECT_EQ(answers.count(), 1) << "the big job was answered before its group was durable";
  store.SetOpen(true);
  ASSERT_TRUE(answers.AwaitCount(2));
  EXPECT_EQ(answers.thread(1), committer);
  EXPECT_EQ(answers.revision(1), 2);
  EXPECT_EQ(store.sizes(), (std::vector<int>{1, 1}));
  EXPECT_EQ(tree.snapshot()->frame_count(), 66);
}

// Leading and the committer alternate, and the answers keep the submit order with consecutive
// revisions: a small job leads; a big and a small job queue behind it and go to the committer
// together; a small job submitted while the committer waits in the store only queues (it must
// not lead beside the committer) and is the committer's next group; then, once the committer
// is idle, a small job leads again on the test thread, and a big one goes to the committer.
TEST(WritePathTest, LeadingAndTheCommitterAlternateInSubmitOrder) {
  FrameTree tree;
  GateStore store;
  constexpr int kMaxTries = 50;
  Answers answers(4 + kMaxTries + 1);
  WritePath path(&tree, &store, 1000, [] {});
  store.Allow(0);
  std::thread::id leader, late;
  std::vector<std::future<void>> submitted;
  Opener opener(&store);
  submitted.push_back(Spawn([&] { path.Submit(PutStatic("world", ""), answers.For(0)); }, &leader));
  ASSERT_TRUE(store.AwaitEntered(1));
  submitted.push_back(Spawn([&] {
    path.Submit(PutMany("c", "world", 100), answers.For(1));
    path.Submit(PutStatic("a", "world"), answers.For(2));
  }));
  ASSERT_TRUE(ReturnsSoon(submitted[1])) << "a Submit waited while the leader was in the store";
  EXPECT_EQ(answers.count(), 0);
  store.Allow(1);
  ASSERT_TRUE(store.AwaitEntered(2));  // the committer holds the big job and "a"
  ASSERT_TRUE(ReturnsSoon(submitted[0])) << "the leader committed 101 queued operations itself";
  submitted.push_back(Spawn([&] { path.Submit(PutStatic("b", "a"), answers.For(3)); }, &late));
  ASSERT_TRUE(ReturnsSoon(submitted[2])) << "a Submit waited while the committer was in the store";
  EXPECT_EQ(answers.count(), 1);
  EXPECT_EQ(store.sizes(), (std::vector<int>{1, 2}));
  store.SetOpen(true);
  ASSERT_TRUE(answers.AwaitCount(4));
  const std::thread::id committer = store.threads()[1];
  // The committer marks itself idle just after its last answer: until then a Submit only
  // queues (and the committer answers it), so this retries (bounded) until one leads.
  int job = 4;
  bool led = false;
  for (; job < 4 + kMaxTries && !led; ++job) {
    path.Submit(PutStatic("d", "b", job), answers.For(job));
    led = answers.count() == job + 1 && answers.thread(job) == std::this_thread::get_id();
    if (!led) {
      ASSERT_TRUE(answers.AwaitCount(job + 1));
      EXPECT_EQ(answers.thread(job), committer) << job;
      absl::SleepFor(absl::Milliseconds(10));
    }
  }
  ASSERT_TRUE(led) << "no small job led once the committer was done";
  const int big = job, jobs = job + 1;
  path.Submit(PutMany("e", "d", 70), answers.For(big));
  ASSERT_TRUE(answers.AwaitCount(jobs));
  std::vector<int> in_order(jobs);
  for (int i = 0; i < jobs; ++i) in_order[i] = i;
  EXPECT_EQ(answers.order(), in_order);
  for (int i = 0; i < jobs; ++i) {
    ASSERT_TRUE(answers.result(i).ok()) << i << ": " << answers.result(i).status();
    EXPECT_EQ(answers.revision(i), i + 1) << i;
  }
  EXPECT_EQ(answers.thread(0), leader);
  EXPECT_NE(committer, leader);
  EXPECT_NE(committer, late);
  EXPECT_NE(committer, std::this_thread::get_id());
  EXPECT_EQ(answers.thread(1), committer);
  EXPECT_EQ(answers.thread(2), committer);
  EXPECT_EQ(answers.thread(3), committer) << "the late small job was not the committer's";
  EXPECT_EQ(answers.thread(big - 1), std::this_thread::get_id());
  EXPECT_EQ(answers.thread(big), committer);
  std::vector<int> sizes = {1, 2};
  sizes.resize(jobs - 1, 1);  // then one group for each job
  EXPECT_EQ(store.sizes(), sizes);
  std::vector<std::thread::id> threads = store.threads();
  ASSERT_EQ(threads.size(), sizes.size());
  EXPECT_EQ(threads[0], leader);
  EXPECT_EQ(threads[2], committer);
  EXPECT_EQ(threads[threads.size() - 2], std::this_thread::get_id());
  EXPECT_EQ(threads.back(), committer);
  EXPECT_EQ(tree.revision(), jobs);
  EXPECT_EQ(tree.snapshot()->frame_count(), 1 + 100 + 3 + 70);
}

// A write submitted from inside a done callback (as gRPC's Finish may run a new call's handler
// inline) only queues: whoever committed the group answers it in its next group, on the same
// thread, after the callback that submitted it returned (no nested commit, no deadlock). Shown
// for a leader (a small first job: both are answered before the leading Submit returns) and
// for the committer (a big first job).
TEST(WritePathTest, SubmitFromADoneCallbackIsAnsweredByTheSameThreadsNextGroup) {
  for (const bool big : {false, true}) {
    SCOPED_TRACE(big ? "the committer" : "a leader");
    FrameTree tree;
    GateStore store;
    Answers answers(2);
    WritePath path(&tree, &store, 1000, [] {});
    std::atomic<int> depth{0};
    int nested_depth = -1;
    bool answered_inside = false;
    WritePath::Done second = answers.For(1);
    WritePath::Done first = answers.For(0);
    path.Submit(WorldAnd(big ? 80 : 0), [&](Result r) {
      first(std::move(r));
      ++depth;
      path.Submit(PutStatic("a", "world"), [&](Result r2) {
        nested_depth = depth.load();
        second(std::move(r2));
      });
      answered_inside = answers.count() == 2;
      --depth;
    });
    if (!big) {
      EXPECT_EQ(answers.count(), 2) << "the leader returned before answering the queued write";
    }
    ASSERT_TRUE(answers.AwaitCount(2)) << "the write submitted from a done callback was lost";
    EXPECT_FALSE(answered_inside) << "answered inside the callback that submitted it";
    EXPECT_EQ(nested_depth, 0);
    EXPECT_EQ(answers.order(), (std::vector<int>{0, 1}));
    EXPECT_EQ(answers.revision(0), 1);
    EXPECT_EQ(answers.revision(1), 2);
    EXPECT_EQ(answers.thread(1), answers.thread(0));
    if (big) {
      EXPECT_NE(answers.thread(0), std::this_thread::get_id());
    } else {
      EXPECT_EQ(answers.thread(0), std::this_thread::get_id());
    }
    EXPECT_EQ(tree.revision(), 2);
    EXPECT_EQ(store.sizes(), (std::vector<int>{1, 1}));  // two groups: the second came later
    EXPECT_EQ(store.threads()[1], store.threads()[0]);
  }
}

// A store failure answers every job of the group with the store's error (a job the tree
// refused as well: it was judged against jobs that are now discarded) and leaves the tree as
// the store has it; once the store works again, so do writes, from the next revision on. The
// failing group is the one queued behind a leader that waits in the store.
TEST(WritePathTest, StoreFailureAnswersTheWholeGroupAndLeavesTheTreeUnchanged) {
  FrameTree tree;
  GateStore store;
  constexpr int kQueued = 5;
  Answers answers(1 + kQueued);
  WritePath path(&tree, &store, 1000, [] {});
  store.SetOpen(false);
  std::thread::id leader;
  std::vector<std::future<void>> submitted;
  Opener opener(&store);
  submitted.push_back(Spawn([&] { path.Submit(PutStatic("world", ""), answers.For(0)); }, &leader));
  ASSERT_TRUE(store.AwaitEntered(1));  // the leader waits in Append with the first write
  store.FailFrom(2);
  submitted.push_back(Spawn([&] {
    for (int i = 0; i < kQueued; ++i) {
      // The last one names an unknown parent: the tree refuses it.
      path.Submit(PutStatic(absl::StrCat("f", i), i + 1 == kQueued ? "nowhere" : "world"),
                  answers.For(1 + i));
    }
  }));
  ASSERT_TRUE(ReturnsSoon(submitted[1])) << "a Submit waited while the leader was in the store";
  EXPECT_EQ(answers.count(), 0);
  store.SetOpen(true);
  ASSERT_TRUE(ReturnsSoon(submitted[0]));
  ASSERT_TRUE(answers.AwaitCount(1 + kQueued));
  ASSERT_TRUE(answers.result(0).ok()) << answers.result(0).status();
  EXPECT_EQ(answers.revision(0), 1);
  for (int i = 1; i <= kQueued; ++i) {
    EXPECT_EQ(answers.result(i).status().code(), absl::StatusCode::kUnavailable)
        << i << ": " << answers.result(i).status();
    EXPECT_NE(answers.result(i).status().message().find("disk I/O error"), std::string::npos) << i;
    EXPECT_EQ(answers.thread(i), leader) << i;  // the leader's next group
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

// The destructor drains the queue: a big job the committer holds in a blocked store, and the
// small writes queued behind it, are all committed and answered, in order, before it returns.
TEST(WritePathTest, TheDestructorAnswersEverythingQueued) {
  FrameTree tree;
  GateStore store;
  constexpr int kJobs = 11;
  Answers answers(kJobs);
  auto path = std::make_unique<WritePath>(&tree, &store, 1000, [] {});
  std::vector<std::future<void>> submitted;
  Opener opener(&store);
  store.SetOpen(false);
  submitted.push_back(Spawn([&] { path->Submit(WorldAnd(70), answers.For(0)); }));
  ASSERT_TRUE(ReturnsSoon(submitted[0])) << "a big job's Submit waited for the store";
  ASSERT_TRUE(store.AwaitEntered(1));  // the committer holds it; the others queue behind it
  submitted.push_back(Spawn([&] {
    for (int i = 1; i < kJobs; ++i) {
      path->Submit(PutStatic(absl::StrCat("f", i), "world"), answers.For(i));
    }
  }));
  ASSERT_TRUE(ReturnsSoon(submitted[1])) << "a Submit waited while the committer was in the store";
  EXPECT_EQ(answers.count(), 0);
  // The store opens a moment after the destructor started (the pause only lets it get to its
  // join first; were it late, the queue would drain all the same: it cannot fail wrongly).
  std::thread open([&] {
    absl::SleepFor(absl::Milliseconds(100));
    store.SetOpen(true);
  });
  path.reset();
  open.join();
  EXPECT_EQ(answers.count(), kJobs);
  std::vector<int> in_order(kJobs);
  for (int i = 0; i < kJobs; ++i) in_order[i] = i;
  EXPECT_EQ(answers.order(), in_order);
  for (int i = 0; i < kJobs; ++i) {
    EXPECT_EQ(answers.revision(i), i + 1) << i << ": " << answers.result(i).status();
    EXPECT_NE(answers.thread(i), std::this_thread::get_id()) << i;
  }
  EXPECT_EQ(store.sizes(), (std::vector<int>{1, kJobs - 1}));
  EXPECT_EQ(tree.revision(), kJobs);
}

// Many threads submit at once on a SQLite store, single frames and (from two of them) batches
// of 70 frames: every write is answered exactly once, with consecutive revisions without gap
// or repeat, several writes share a transaction, every big batch is answered by the committer
// (a thread that submits none), Flush() returns only once everything submitted before it is
// answered, the destructor leaves nothing unanswered, and all of it is in the file when
// reopened.
TEST(WritePathTest, ConcurrentSubmittersOnSqliteAreAllAnsweredWithConsecutiveRevisions) {
  const std::string db =
      absl::StrCat(::testing::TempDir(), "/frametree-write-path-", getpid(), ".db");
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((db + suffix).c_str());
  auto opened = store::SqliteStore::Open(db);
  ASSERT_TRUE(opened.ok()) << opened.status();
  std::unique_ptr<store::SqliteStore> store = *std::move(opened);
  FrameTree tree;
  std::atomic<int> published{0};
  constexpr int kThreads = 8, kPerThread = 60, kTotal = kThreads * kPerThread;
  constexpr int kBigFrames = 70, kBigWriters = 2, kBigEvery = 10;
  absl::Mutex mu;
  std::vector<int64_t> revisions;
  std::vector<std::thread::id> submitters(kThreads), big_answerers;
  std::atomic<int> answered{0}, submitted{0}, failures{0};
  auto path = std::make_unique<WritePath>(&tree, store.get(), 100000, [&] { ++published; });
  std::atomic<std::thread::id> root_thread{};
  path->Submit(PutStatic("world", ""), [&](Result r) {
    EXPECT_TRUE(r.ok()) << r.status();
    root_thread = std::this_thread::get_id();
  });
  EXPECT_EQ(root_thread.load(), std::this_thread::get_id()) << "the first write did not lead";
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      submitters[t] = std::this_thread::get_id();
      for (int i = 0; i < kPerThread; ++i) {
        const bool big = t < kBigWriters && i % kBigEvery == 0;
        WriteBatch batch = PutStatic(absl::StrCat("t", t), "world", i);
        if (big) {
          for (int j = 0; j < kBigFrames; ++j) {
            batch.ops.push_back(PutStatic(absl::StrCat("t", t, "x", j), "world", i).ops[0]);
          }
        }
        path->Submit(std::move(batch), [&, big](Result r) {
          absl::MutexLock lock(&mu);
          if (!r.ok()) {
            ++failures;
          } else {
            revisions.push_back((*r)->revision);
          }
          if (big) big_answerers.push_back(std::this_thread::get_id());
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
  path.reset();
  EXPECT_EQ(failures.load(), 0);
  ASSERT_EQ(answered.load(), kTotal);
  std::sort(revisions.begin(), revisions.end());
  ASSERT_EQ(revisions.size(), static_cast<size_t>(kTotal));
  for (size_t i = 0; i < revisions.size(); ++i) {
    ASSERT_EQ(revisions[i], static_cast<int64_t>(i) + 2);
  }
  EXPECT_EQ(tree.revision(), 1 + kTotal);
  EXPECT_LT(published.load(), 1 + kTotal) << "no two writes shared a transaction";
  ASSERT_EQ(big_answerers.size(), static_cast<size_t>(kBigWriters * kPerThread / kBigEvery));
  for (const std::thread::id& id : big_answerers) {
    EXPECT_EQ(std::count(submitters.begin(), submitters.end(), id), 0)
        << "a batch of " << 1 + kBigFrames << " frames was committed by a submitting thread";
    EXPECT_NE(id, std::this_thread::get_id());
  }
  store.reset();
  // Everything acknowledged is stored.
  auto reopened = store::SqliteStore::Open(db);
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  auto state = (*reopened)->Load();
  ASSERT_TRUE(state.ok()) << state.status();
  EXPECT_EQ(state->revision, 1 + kTotal);
  EXPECT_EQ(state->frames.size(), 1u + kThreads + kBigWriters * kBigFrames);
  reopened->reset();
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((db + suffix).c_str());
}

// The TTL sweeper's SubmitExpiry on a durable store is committed like a write, but never by the
// sweeper's own thread (a leader goes on while writes keep coming, and the next sweeps would
// wait for it): SubmitExpiry returns while the store is closed, and the committer thread
// commits it. The expired frame is then gone from the tree and from the stored revision; a
// sweep that finds nothing to expire makes no revision and no store call.
TEST(WritePathTest, ExpiryIsCommittedDurablyByTheCommitterNeverTheSweeper) {
  std::atomic<TimeNs> now{1'000'000'000'000};
  FrameTreeOptions options;
  options.clock = [&] { return now.load(); };
  FrameTree tree(options);
  GateStore store;
  WritePath path(&tree, &store, 1000, [] {});
  std::thread::id sweeper;
  std::future<void> swept;
  Opener opener(&store);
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
  store.SetOpen(false);
  swept = Spawn([&] { path.SubmitExpiry(now.load()); }, &sweeper);
  ASSERT_TRUE(ReturnsSoon(swept)) << "SubmitExpiry waited for the store";
  ASSERT_TRUE(store.AwaitEntered(3));
  EXPECT_EQ(tree.revision(), 2) << "published before it was durable";
  store.SetOpen(true);
  path.Flush();
  EXPECT_EQ(tree.revision(), 3);
  EXPECT_FALSE(tree.snapshot()->Contains("probe"));
  EXPECT_EQ(store.sizes(), (std::vector<int>{1, 1, 1}));
  EXPECT_NE(store.threads().back(), sweeper);
  EXPECT_NE(store.threads().back(), std::this_thread::get_id());
  ASSERT_NE(store.last(), nullptr);
  EXPECT_EQ(store.last()->revision(), 3);
  EXPECT_FALSE(store.last()->Contains("probe"));
  EXPECT_TRUE(store.last()->Contains("world"));
}

// While a leader, a gRPC callback thread, waits for the store with a write, gRPC answers other
// calls through a real channel (gRPC 1.51 runs at least 2 callback threads): reads, at the
// stored revision (the staged write is not published), and a second write, which only queues
// (it is in no store call); both writes are answered, in order, once the store returns.
TEST(WritePathTest, ReadsAreAnsweredThroughGrpcWhileALeaderWaitsInTheStore) {
  auto owned = std::make_unique<GateStore>();
  GateStore* store = owned.get();
  ServiceOptions service_options;
  service_options.ttl_sweep_interval = absl::ZeroDuration();
  auto service = FrameTreeService::Create({}, service_options,
                                          std::make_unique<store::Store>(std::move(owned)));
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
  int64_t first_revision = 0, second_revision = 0;
  grpc::Status first_status, second_status;
  std::vector<std::future<void>> calls;
  Opener opener(store);  // opens the store before the calls are waited for
  store->SetOpen(false);
  calls.push_back(Spawn([&] { first_status = put(writer.get(), "a", "world", &first_revision); }));
  ASSERT_TRUE(store->AwaitEntered(2));  // a gRPC thread leads, waiting in Append with "a"
  calls.push_back(
      Spawn([&] { second_status = put(second_writer.get(), "b", "world", &second_revision); }));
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
  EXPECT_EQ(calls[0].wait_for(std::chrono::seconds(0)), std::future_status::timeout);
  store->SetOpen(true);
  ASSERT_TRUE(ReturnsSoon(calls[0]));
  ASSERT_TRUE(ReturnsSoon(calls[1]));
  EXPECT_TRUE(first_status.ok()) << first_status.error_message();
  EXPECT_TRUE(second_status.ok()) << second_status.error_message();
  EXPECT_EQ(first_revision, 2);
  EXPECT_EQ(second_revision, 3);
  EXPECT_EQ(store->sizes(), (std::vector<int>{1, 1, 1}));
  server->Shutdown();
  // The service (and the store it owns) goes last, after the Opener.
}

}  // namespace
}  // namespace frametree::server
