// The write queue: who commits (a Push that finds no one committing leads while the queue is
// small; bigger queues and pushes without may_lead go to the committer), groups of at most
// max_group jobs in push order, coalesced expiries, Flush waiting for the answers, and Stop
// refusing new jobs while the committer still gets what was queued. Every wait is bounded.
#include "store/write_queue.h"

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <future>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"

namespace frametree::store {
namespace {

using Pushed = WriteQueue::Pushed;

constexpr auto kPatience = std::chrono::seconds(10);

WriteJob Batch(int ops, WriteDone done = nullptr) {
  WriteJob job;
  for (int i = 0; i < ops; ++i) job.batch.ops.push_back(DeleteFrame{absl::StrCat("f", i), false});
  job.done = std::move(done);
  return job;
}

WriteJob Expiry(TimeNs now) {
  WriteJob job;
  job.expiry = true;
  job.now_ns = now;
  return job;
}

// TakeToCommit, bounded: a queue that never hands the committer its jobs aborts the test with
// a message rather than hanging it.
bool TakeToCommitSoon(WriteQueue& q, std::vector<WriteJob>* group) {
  std::packaged_task<bool()> take([&] { return q.TakeToCommit(group); });
  std::future<bool> taken = take.get_future();
  std::thread thread(std::move(take));
  if (taken.wait_for(kPatience) != std::future_status::ready) {
    std::fprintf(stderr, "TakeToCommit did not return within 10 s\n");
    std::abort();
  }
  thread.join();
  return taken.get();
}

WriteQueue::Options Leading(int64_t max_leader_ops, size_t max_group = 100) {
  WriteQueue::Options o;
  o.max_group = max_group;
  o.max_leader_ops = max_leader_ops;
  return o;
}

TEST(WriteQueue, ASmallPushLeadsAndOthersQueueBehindTheLeader) {
  WriteQueue q(Leading(4));
  EXPECT_EQ(q.Push(Batch(2), /*may_lead=*/true), Pushed::kLead);
  // While it leads, every push only queues, whatever its size.
  EXPECT_EQ(q.Push(Batch(1), true), Pushed::kQueued);
  EXPECT_EQ(q.Push(Batch(1), true), Pushed::kQueued);
  std::vector<WriteJob> group;
  ASSERT_TRUE(q.TakeToLead(&group));
  ASSERT_EQ(group.size(), 3u);  // in push order
  EXPECT_EQ(group[0].batch.ops.size(), 2u);
  group.clear();
  EXPECT_FALSE(q.TakeToLead(&group));                // empty: no longer leading
  EXPECT_EQ(q.Push(Batch(1), true), Pushed::kLead);  // so the next push leads
}

TEST(WriteQueue, ABigQueueGoesToTheCommitterAndPushesWithoutMayLeadNeverLead) {
  WriteQueue q(Leading(4));
  EXPECT_EQ(q.Push(Batch(5), true), Pushed::kQueued);  // more than 4 operations
  std::vector<WriteJob> group;
  ASSERT_TRUE(TakeToCommitSoon(q, &group));  // handed to the committer: returns at once
  EXPECT_EQ(group.size(), 1u);
  group.clear();
  // The committer is still active: it finds the queue empty and waits; the push of an
  // expiry (an operation count of 1) goes to it too, since it may not lead.
  std::future<bool> taken = std::async(std::launch::async, [&] { return q.TakeToCommit(&group); });
  EXPECT_EQ(q.Push(Expiry(7), /*may_lead=*/false), Pushed::kQueued);
  ASSERT_EQ(taken.wait_for(kPatience), std::future_status::ready);
  EXPECT_TRUE(taken.get());
  ASSERT_EQ(group.size(), 1u);
  EXPECT_TRUE(group[0].expiry);
  EXPECT_EQ(group[0].now_ns, 7);
  q.Stop();
  group.clear();
  EXPECT_FALSE(TakeToCommitSoon(q, &group));
}

TEST(WriteQueue, ALeaderHandsAQueueGrownBeyondTheLimitToTheCommitter) {
  WriteQueue q(Leading(4, /*max_group=*/2));
  ASSERT_EQ(q.Push(Batch(1), true), Pushed::kLead);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(q.Push(Batch(1), true), Pushed::kQueued);
  std::vector<WriteJob> group;
  // 5 operations queued: more than the leader may commit.
  EXPECT_FALSE(q.TakeToLead(&group));
  EXPECT_TRUE(group.empty());
  // Groups of at most max_group, in push order.
  ASSERT_TRUE(TakeToCommitSoon(q, &group));
  EXPECT_EQ(group.size(), 2u);
  group.clear();
  ASSERT_TRUE(TakeToCommitSoon(q, &group));
  EXPECT_EQ(group.size(), 2u);
  group.clear();
  ASSERT_TRUE(TakeToCommitSoon(q, &group));
  EXPECT_EQ(group.size(), 1u);
}

TEST(WriteQueue, CoalescedExpiriesAreDroppedWhileOneWaits) {
  WriteQueue::Options o;
  o.coalesce_expiries = true;
  WriteQueue q(o);
  EXPECT_EQ(q.Push(Expiry(1), false), Pushed::kQueued);
  EXPECT_EQ(q.Push(Expiry(2), false), Pushed::kRefused);
  std::vector<WriteJob> group;
  ASSERT_TRUE(TakeToCommitSoon(q, &group));
  EXPECT_EQ(group[0].now_ns, 1);
  q.Answered(1);
  // Taken: the next one queues again.
  EXPECT_EQ(q.Push(Expiry(3), false), Pushed::kQueued);
  // Without coalescing both queue.
  WriteQueue plain(WriteQueue::Options{});
  EXPECT_EQ(plain.Push(Expiry(1), false), Pushed::kQueued);
  EXPECT_EQ(plain.Push(Expiry(2), false), Pushed::kQueued);
}

TEST(WriteQueue, FlushWaitsForTheAnswersOfWhatWasPushedBeforeIt) {
  WriteQueue q(Leading(0));
  EXPECT_EQ(q.Push(Batch(1), false), Pushed::kQueued);
  EXPECT_EQ(q.Push(Batch(1), false), Pushed::kQueued);
  std::atomic<bool> flushed{false};
  std::future<void> flush = std::async(std::launch::async, [&] {
    q.Flush(absl::InfiniteDuration());
    flushed = true;
  });
  std::vector<WriteJob> group;
  ASSERT_TRUE(TakeToCommitSoon(q, &group));
  q.Answered(1);
  EXPECT_FALSE(flushed.load()) << "one of two jobs answered";
  q.Answered(1);
  ASSERT_EQ(flush.wait_for(kPatience), std::future_status::ready);
  EXPECT_TRUE(flushed.load());
  // A bounded Flush returns after its timeout even when nothing is answered.
  EXPECT_EQ(q.Push(Batch(1), false), Pushed::kQueued);
  q.Flush(absl::Milliseconds(1));
}

TEST(WriteQueue, StopRefusesNewJobsAndTheCommitterDrainsTheQueued) {
  WriteQueue q(Leading(0));
  EXPECT_EQ(q.Push(Batch(1), false), Pushed::kQueued);
  q.Stop();
  std::string refused;
  EXPECT_EQ(q.Push(Batch(1,
                         [&](absl::StatusOr<std::shared_ptr<const ChangeEvent>> r) {
                           EXPECT_EQ(r.status().code(), absl::StatusCode::kUnavailable);
                           refused = std::string(r.status().message());
                         }),
                   false),
            Pushed::kRefused);
  EXPECT_EQ(refused, "server shutting down");
  std::vector<WriteJob> group;
  ASSERT_TRUE(TakeToCommitSoon(q, &group));
  EXPECT_EQ(group.size(), 1u);
  group.clear();
  EXPECT_FALSE(TakeToCommitSoon(q, &group));
}

TEST(WriteQueue, AStoppedIdleCommitterIsWokenAndReturns) {
  WriteQueue q(Leading(0));
  std::vector<WriteJob> group;
  std::future<bool> taken = std::async(std::launch::async, [&] { return q.TakeToCommit(&group); });
  q.Stop();
  ASSERT_EQ(taken.wait_for(kPatience), std::future_status::ready);
  EXPECT_FALSE(taken.get());
}

}  // namespace
}  // namespace frametree::store
