// The watch hub and its fan-out pool without gRPC: fake watchers on many threads, so that the
// ThreadSanitizer suite covers the registry, the walks and the removal handshake.
#include "server/watch_hub.h"

#include <gtest/gtest.h>

#include <atomic>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "server/fan_out_pool.h"

namespace frametree::server {
namespace {

// Long enough for any loaded machine; the tests wait on conditions, never on this.
constexpr absl::Duration kDeadline = absl::Seconds(30);

class FakeWatcher final : public Watcher {
 public:
  explicit FakeWatcher(std::string connection) : Watcher(std::move(connection)) {}
  void Poke() override {
    EXPECT_FALSE(removed_.load()) << "poked after Remove returned";
    absl::MutexLock lock(&mu_);
    ++pokes_;
    threads_.push_back(std::this_thread::get_id());
    if (on_poke_) on_poke_(pokes_);
  }
  void Stop(const absl::Status& status) override {
    absl::MutexLock lock(&mu_);
    stops_.push_back(status);
  }
  void Revalidate() override { revalidations_.fetch_add(1); }

  int pokes() {
    absl::MutexLock lock(&mu_);
    return pokes_;
  }
  bool WaitForPokes(int n) {
    absl::MutexLock lock(&mu_);
    auto enough = [this, n]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return pokes_ >= n; };
    return mu_.AwaitWithTimeout(absl::Condition(&enough), kDeadline);
  }
  std::vector<std::thread::id> threads() {
    absl::MutexLock lock(&mu_);
    return threads_;
  }
  std::vector<absl::Status> stops() {
    absl::MutexLock lock(&mu_);
    return stops_;
  }
  // Runs inside Poke (under the watcher's lock), with the number of pokes so far.
  void OnPoke(std::function<void(int)> f) {
    absl::MutexLock lock(&mu_);
    on_poke_ = std::move(f);
  }
  void MarkRemoved() { removed_.store(true); }
  int revalidations() const { return revalidations_.load(); }

 private:
  absl::Mutex mu_;
  int pokes_ ABSL_GUARDED_BY(mu_) = 0;
  std::vector<std::thread::id> threads_ ABSL_GUARDED_BY(mu_);
  std::vector<absl::Status> stops_ ABSL_GUARDED_BY(mu_);
  std::function<void(int)> on_poke_ ABSL_GUARDED_BY(mu_);
  std::atomic<bool> removed_{false};
  std::atomic<int> revalidations_{0};
};

TEST(FanOutPoolTest, RunsEveryPartOnceThePartZeroOnTheCaller) {
  FanOutPool pool(3);
  ASSERT_EQ(pool.threads(), 3);
  for (int round = 0; round < 500; ++round) {
    const int parts = 1 + round % 3;
    std::vector<int> runs(3, 0);  // each part writes only its own slot
    std::vector<std::thread::id> where(3);
    pool.Run(parts, [&](int part) {
      ++runs[part];
      where[part] = std::this_thread::get_id();
    });
    for (int part = 0; part < 3; ++part) {
      ASSERT_EQ(runs[part], part < parts ? 1 : 0) << "round " << round << " part " << part;
    }
    EXPECT_EQ(where[0], std::this_thread::get_id());
    if (parts > 1) {
      EXPECT_NE(where[1], std::this_thread::get_id());
    }
  }
}

TEST(WatchHubTest, EveryWatcherIsPokedAndAConnectionStaysOnOneThread) {
  WatchHub hub(/*max_watchers=*/100, /*fanout_threads=*/2);
  std::vector<std::unique_ptr<FakeWatcher>> watchers;
  for (int i = 0; i < 12; ++i) {
    watchers.push_back(std::make_unique<FakeWatcher>("conn-" + std::to_string(i % 3)));
    ASSERT_TRUE(hub.Add(watchers.back().get()).ok());
  }
  EXPECT_EQ(hub.count(), 12);
  for (int commit = 1; commit <= 20; ++commit) hub.NotifyAll();
  std::map<std::string, std::thread::id> thread_of;
  std::set<std::thread::id> threads_used;
  for (auto& w : watchers) {
    EXPECT_EQ(w->pokes(), 20);
    for (std::thread::id t : w->threads()) {
      threads_used.insert(t);
      auto [it, first] = thread_of.emplace(w->connection(), t);
      if (!first) {
        EXPECT_EQ(it->second, t) << w->connection() << " was poked from two threads";
      }
    }
  }
  EXPECT_EQ(threads_used.size(), 2u) << "three connections on two threads use both";
  for (auto& w : watchers) hub.Remove(w.get());
  EXPECT_EQ(hub.count(), 0);
}

TEST(WatchHubTest, ANotifyDuringAWalkMakesTheWalkGoRoundAgain) {
  WatchHub hub(/*max_watchers=*/10, /*fanout_threads=*/1);
  FakeWatcher w("conn");
  ASSERT_TRUE(hub.Add(&w).ok());
  std::thread second;
  absl::Notification second_returned;
  w.OnPoke([&](int pokes) {
    if (pokes != 1) return;
    // A commit arrives while the first walk is in this Poke: its NotifyAll returns at once
    // (it does not wait for this walk) and the running walk owes it one more round.
    second = std::thread([&] {
      hub.NotifyAll();
      second_returned.Notify();
    });
    ASSERT_TRUE(second_returned.WaitForNotificationWithTimeout(kDeadline));
  });
  hub.NotifyAll();
  second.join();
  EXPECT_EQ(w.pokes(), 2) << "the walk did not go round again for the commit made during it";
  hub.Remove(&w);
}

TEST(WatchHubTest, RemoveWaitsForTheWalkThatIsPokingTheWatcher) {
  WatchHub hub(/*max_watchers=*/10, /*fanout_threads=*/1);
  FakeWatcher w("conn");
  ASSERT_TRUE(hub.Add(&w).ok());
  absl::Notification in_poke, release, removed;
  std::atomic<bool> poke_done{false};
  w.OnPoke([&](int) {
    in_poke.Notify();
    ASSERT_TRUE(release.WaitForNotificationWithTimeout(kDeadline));
    // Remove, called meanwhile, has not returned: the walk still holds the watcher.
    EXPECT_FALSE(removed.HasBeenNotified()) << "Remove returned while the watcher was poked";
    poke_done.store(true);
  });
  std::thread walker([&] { hub.NotifyAll(); });
  ASSERT_TRUE(in_poke.WaitForNotificationWithTimeout(kDeadline));
  std::thread remover([&] {
    hub.Remove(&w);
    EXPECT_TRUE(poke_done.load()) << "Remove returned before the walk left the watcher";
    removed.Notify();
  });
  // Give Remove the chance to return early (it must not); it cannot return before `release`.
  EXPECT_FALSE(removed.WaitForNotificationWithTimeout(absl::Milliseconds(200)));
  release.Notify();
  walker.join();
  remover.join();
  EXPECT_TRUE(removed.HasBeenNotified());
}

// Commits from two threads, watchers added, poked, removed and deleted from two others: the
// hub's registry, its walks and the removal handshake under ThreadSanitizer (and a deleted
// watcher that a walk still reached would be a use after free under ASan).
TEST(WatchHubTest, CommitsAddsAndRemovesOnManyThreads) {
  WatchHub hub(/*max_watchers=*/1000, /*fanout_threads=*/2);
  std::atomic<bool> stop{false};
  std::vector<std::thread> committers;
  for (int c = 0; c < 2; ++c) {
    committers.emplace_back([&] {
      while (!stop.load()) hub.NotifyAll();
    });
  }
  std::vector<std::thread> clients;
  std::atomic<int> served{0};
  for (int c = 0; c < 2; ++c) {
    clients.emplace_back([&, c] {
      for (int i = 0; i < 100; ++i) {
        auto w = std::make_unique<FakeWatcher>("conn-" + std::to_string(c) + "-" +
                                               std::to_string(i % 4));
        ASSERT_TRUE(hub.Add(w.get()).ok());
        ASSERT_TRUE(w->WaitForPokes(1)) << "a registered watcher was never poked";
        hub.Remove(w.get());
        w->MarkRemoved();
        w.reset();
        served.fetch_add(1);
      }
    });
  }
  for (auto& t : clients) t.join();
  stop.store(true);
  for (auto& t : committers) t.join();
  EXPECT_EQ(served.load(), 200);
  EXPECT_EQ(hub.count(), 0);
}

TEST(WatchHubTest, ShutdownStopsEveryWatcherWithUnavailableAndRefusesNewOnes) {
  WatchHub hub(/*max_watchers=*/10, /*fanout_threads=*/2);
  FakeWatcher a("conn-a"), b("conn-b");
  ASSERT_TRUE(hub.Add(&a).ok());
  ASSERT_TRUE(hub.Add(&b).ok());
  hub.ShutdownAll();
  for (FakeWatcher* w : {&a, &b}) {
    ASSERT_EQ(w->stops().size(), 1u);
    EXPECT_EQ(w->stops()[0].code(), absl::StatusCode::kUnavailable);
    EXPECT_NE(w->stops()[0].message().find("shutting down"), absl::string_view::npos);
  }
  FakeWatcher late("conn-c");
  EXPECT_EQ(hub.Add(&late).code(), absl::StatusCode::kUnavailable);
  hub.Remove(&a);
  hub.Remove(&b);
}

TEST(WatchHubTest, ALimitOfWatchersIsResourceExhaustedNamingTheFlag) {
  WatchHub hub(/*max_watchers=*/2, /*fanout_threads=*/1);
  FakeWatcher a("c"), b("c"), c("c");
  ASSERT_TRUE(hub.Add(&a).ok());
  ASSERT_TRUE(hub.Add(&b).ok());
  absl::Status third = hub.Add(&c);
  EXPECT_EQ(third.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(third.message().find("--max_watchers"), absl::string_view::npos) << third;
  hub.Remove(&a);
  EXPECT_TRUE(hub.Add(&c).ok()) << "a removed watcher frees its place";
  hub.RevalidateAll();
  EXPECT_EQ(b.revalidations(), 1);
  EXPECT_EQ(c.revalidations(), 1);
  EXPECT_EQ(a.revalidations(), 0);
  hub.Remove(&b);
  hub.Remove(&c);
}

}  // namespace
}  // namespace frametree::server
