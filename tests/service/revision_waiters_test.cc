// RevisionWaiters: a parked read runs exactly once, when its revision arrives or its deadline
// passes, whichever is first, on the waiters' own thread; at once when it is due already; and
// at Shutdown.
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
  // Parked reads run on the waiters' own thread: wait (bounded) until `done` holds.
  template <typename Done>
  static bool Eventually(Done done) {
    for (const absl::Time end = absl::Now() + absl::Seconds(10); absl::Now() < end;) {
      if (done()) return true;
      absl::SleepFor(absl::Milliseconds(1));
    }
    return done();
  }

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
  absl::Mutex mu;
  std::vector<int> order;
  auto record = [&](int r) {
    return [&, r] {
      absl::MutexLock lock(&mu);
      order.push_back(r);
    };
  };
  auto seen = [&] {
    absl::MutexLock lock(&mu);
    return order;
  };
  const std::thread::id caller = std::this_thread::get_id();
  std::atomic<bool> ran_on_caller{false};
  waiters_.RunAt(7, absl::InfiniteFuture(), record(7));
  waiters_.RunAt(6, absl::InfiniteFuture(), [&] {
    if (std::this_thread::get_id() == caller) ran_on_caller = true;
    record(6)();
  });
  waiters_.RunAt(9, absl::InfiniteFuture(), record(9));
  EXPECT_EQ(waiters_.parked(), 3);
  waiters_.Notify();  // nothing new applied
  absl::SleepFor(absl::Milliseconds(20));
  EXPECT_TRUE(seen().empty());
  revision_ = 7;
  waiters_.Notify();
  ASSERT_TRUE(Eventually([&] { return seen().size() == 2; }));
  EXPECT_EQ(seen(), (std::vector<int>{6, 7}));
  EXPECT_FALSE(ran_on_caller.load()) << "a parked read ran on the notifying thread";
  revision_ = 9;
  waiters_.Notify();
  waiters_.Notify();
  ASSERT_TRUE(Eventually([&] { return waiters_.parked() == 0 && seen().size() == 3; }));
  EXPECT_EQ(seen(), (std::vector<int>{6, 7, 9}));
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
  EXPECT_TRUE(Eventually([&] { return late.load() == 1; }));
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
  ASSERT_TRUE(Eventually([&] { return waiters_.parked() == 0; }));
  // The last reads taken may still be running: wait for their counts too.
  ASSERT_TRUE(Eventually([&] {
    for (int i = 0; i < kReads; ++i) {
      if (runs[i].load() == 0) return false;
    }
    return true;
  }));
  for (int i = 0; i < kReads; ++i) ASSERT_EQ(runs[i].load(), 1) << "read " << i;
  EXPECT_EQ(early.load(), 0);
  EXPECT_EQ(waiters_.parked(), 0);
}

}  // namespace
}  // namespace frametree::server
