// RevisionWaiters: a parked read runs exactly once, when its revision arrives or its deadline
// passes, whichever is first; at once when it is due already; and at Shutdown.
#include "server/revision_waiters.h"

#include <atomic>
#include <thread>
#include <vector>

#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "gtest/gtest.h"

namespace frametree::server {
namespace {

class RevisionWaitersTest : public ::testing::Test {
 protected:
  std::atomic<int64_t> revision_{5};
  RevisionWaiters waiters_{[this] { return revision_.load(); }};
};

TEST_F(RevisionWaitersTest, RunsAtOnceWhenTheRevisionIsThere) {
  int runs = 0;
  waiters_.RunAt(5, absl::InfiniteFuture(), [&] { ++runs; });
  waiters_.RunAt(3, absl::InfiniteFuture(), [&] { ++runs; });
  EXPECT_EQ(runs, 2);
  EXPECT_EQ(waiters_.parked(), 0);
}

TEST_F(RevisionWaitersTest, RunsWhenTheRevisionArrivesAndOnlyThen) {
  std::vector<int> order;
  waiters_.RunAt(7, absl::InfiniteFuture(), [&] { order.push_back(7); });
  waiters_.RunAt(6, absl::InfiniteFuture(), [&] { order.push_back(6); });
  waiters_.RunAt(9, absl::InfiniteFuture(), [&] { order.push_back(9); });
  EXPECT_EQ(waiters_.parked(), 3);
  waiters_.Notify();  // nothing new applied
  EXPECT_TRUE(order.empty());
  revision_ = 7;
  waiters_.Notify();
  EXPECT_EQ(order, (std::vector<int>{6, 7}));
  revision_ = 9;
  waiters_.Notify();
  waiters_.Notify();
  EXPECT_EQ(order, (std::vector<int>{6, 7, 9}));
  EXPECT_EQ(waiters_.parked(), 0);
}

TEST_F(RevisionWaitersTest, RunsAtTheDeadlineWhenTheRevisionNeverComes) {
  absl::Notification ran;
  const absl::Time start = absl::Now();
  absl::Time ran_at;
  waiters_.RunAt(100, start + absl::Milliseconds(50), [&] {
    ran_at = absl::Now();
    ran.Notify();
  });
  // A later deadline parked after an earlier one does not hold the earlier one up.
  std::atomic<int> late{0};
  waiters_.RunAt(100, start + absl::Seconds(30), [&] { ++late; });
  ASSERT_TRUE(ran.WaitForNotificationWithTimeout(absl::Seconds(10)));
  EXPECT_GE(ran_at - start, absl::Milliseconds(50));
  EXPECT_EQ(late.load(), 0);
  EXPECT_EQ(waiters_.parked(), 1);
  revision_ = 100;
  waiters_.Notify();
  EXPECT_EQ(late.load(), 1);
}

TEST_F(RevisionWaitersTest, ShutdownRunsWhatIsParkedAndLaterOnesAtOnce) {
  int runs = 0;
  waiters_.RunAt(50, absl::InfiniteFuture(), [&] { ++runs; });
  waiters_.RunAt(60, absl::InfiniteFuture(), [&] { ++runs; });
  waiters_.Shutdown();
  EXPECT_EQ(runs, 2);
  waiters_.RunAt(70, absl::InfiniteFuture(), [&] { ++runs; });
  EXPECT_EQ(runs, 3);
}

// Writers advance the revision and notify while readers park: every read runs exactly once,
// never before its revision (or its deadline), whichever thread gets there.
TEST_F(RevisionWaitersTest, EveryReadRunsExactlyOnceUnderConcurrency) {
  constexpr int kReads = 4000;
  std::vector<std::atomic<int>> runs(kReads);
  std::atomic<int> early{0};
  std::thread writer([&] {
    for (int r = 6; r <= 5 + kReads / 4; ++r) {
      revision_ = r;
      waiters_.Notify();
    }
  });
  std::vector<std::thread> readers;
  for (int t = 0; t < 4; ++t) {
    readers.emplace_back([&, t] {
      for (int i = t; i < kReads; i += 4) {
        const int64_t want = 6 + i / 4;
        // Every tenth read has a deadline that may pass first.
        const absl::Time deadline =
            i % 10 == 0 ? absl::Now() + absl::Microseconds(100) : absl::InfiniteFuture();
        waiters_.RunAt(want, deadline, [&, i, want, deadline] {
          if (revision_.load() < want && absl::Now() < deadline) ++early;
          ++runs[i];
        });
      }
    });
  }
  for (std::thread& t : readers) t.join();
  writer.join();
  revision_ = 1 << 30;
  waiters_.Notify();
  for (int i = 0; i < kReads; ++i) ASSERT_EQ(runs[i].load(), 1) << "read " << i;
  EXPECT_EQ(early.load(), 0);
  EXPECT_EQ(waiters_.parked(), 0);
}

}  // namespace
}  // namespace frametree::server
