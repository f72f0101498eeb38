// Helpers of the write path's tests: batches, a durable store with a gate (GateStore), the
// answers of a test's jobs, and bounded waits.
#ifndef FRAMETREE_TESTS_SERVICE_WRITE_PATH_TEST_UTIL_H_
#define FRAMETREE_TESTS_SERVICE_WRITE_PATH_TEST_UTIL_H_

#include <algorithm>
#include <climits>
#include <functional>
#include <future>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "gtest/gtest.h"
#include "server/write_path.h"
#include "store/store.h"

namespace frametree::server::write_path_testing {

using Result = absl::StatusOr<std::shared_ptr<const ChangeEvent>>;

inline constexpr absl::Duration kPatience = absl::Seconds(10);

inline WriteBatch PutStatic(const std::string& name, const std::string& parent, double x = 0) {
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

// One batch of `frames` static frames `<prefix>0`, `<prefix>1`, ... under `parent`.
inline WriteBatch PutMany(const std::string& prefix, const std::string& parent, int frames) {
  WriteBatch batch = PutStatic(absl::StrCat(prefix, 0), parent);
  for (int i = 1; i < frames; ++i) {
    batch.ops.push_back(PutStatic(absl::StrCat(prefix, i), parent).ops[0]);
  }
  return batch;
}

// One batch: the root "world" and `children` static frames c0, c1, ... under it.
inline WriteBatch WorldAnd(int children) {
  WriteBatch batch = PutStatic("world", "");
  for (int i = 0; i < children; ++i) {
    batch.ops.push_back(PutStatic(absl::StrCat("c", i), "world").ops[0]);
  }
  return batch;
}

// A durable store that keeps nothing but the last revision it was given. Append records the
// group's size and the thread that called it, and waits at a gate: Append call number n (from
// 1) passes once n <= the allowance (Allow(n); SetOpen(true): all, SetOpen(false): none from
// now on). It can be made to fail from a given call on. Groups are committed one at a time:
// the test that owns a GateStore fails if two Append calls ever overlapped.
class GateStore final : public store::LocalStore {
 public:
  ~GateStore() override {
    absl::MutexLock lock(&mu_);
    EXPECT_LE(most_inside_, 1) << "two groups were in the store at once";
  }
  absl::StatusOr<store::PersistedState> Load() override { return store::PersistedState{}; }
  absl::Status Append(absl::Span<const std::shared_ptr<const Snapshot>> revisions) override {
    absl::MutexLock lock(&mu_);
    sizes_.push_back(static_cast<int>(revisions.size()));
    threads_.push_back(std::this_thread::get_id());
    ++inside_;
    most_inside_ = std::max(most_inside_, inside_);
    struct Arg {
      GateStore* self;
      int call;
    } arg{this, static_cast<int>(sizes_.size())};
    mu_.Await(absl::Condition(
        +[](Arg* a) ABSL_NO_THREAD_SAFETY_ANALYSIS { return a->call <= a->self->allowed_; }, &arg));
    --inside_;
    if (fail_from_ > 0 && arg.call >= fail_from_) {
      return absl::UnavailableError("test store: disk I/O error");
    }
    if (!revisions.empty()) last_ = revisions.back();
    return absl::OkStatus();
  }
  bool durable() const override { return true; }
  std::string Describe() const override { return "test"; }

  void SetOpen(bool open) {
    absl::MutexLock lock(&mu_);
    allowed_ = open ? INT_MAX : static_cast<int>(sizes_.size());
  }
  // Lets Append calls 1..calls return (the later ones wait).
  void Allow(int calls) {
    absl::MutexLock lock(&mu_);
    allowed_ = calls;
  }
  void FailFrom(int call) {
    absl::MutexLock lock(&mu_);
    fail_from_ = call;
  }
  // Whether `n` Append calls were made (waits for them at most kPatience).
  bool AwaitEntered(int n) {
    absl::MutexLock lock(&mu_);
    want_ = n;
    return mu_.AwaitWithTimeout(absl::Condition(this, &GateStore::Entered), kPatience);
  }
  std::vector<int> sizes() {
    absl::MutexLock lock(&mu_);
    return sizes_;
  }
  // The thread that made each Append call, in call order.
  std::vector<std::thread::id> threads() {
    absl::MutexLock lock(&mu_);
    return threads_;
  }
  // The newest revision stored (nullptr: none yet).
  std::shared_ptr<const Snapshot> last() {
    absl::MutexLock lock(&mu_);
    return last_;
  }

 private:
  bool Entered() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return static_cast<int>(sizes_.size()) >= want_;
  }

  absl::Mutex mu_;
  int allowed_ ABSL_GUARDED_BY(mu_) = INT_MAX;
  int fail_from_ ABSL_GUARDED_BY(mu_) = 0;
  int want_ ABSL_GUARDED_BY(mu_) = 0;
  int inside_ ABSL_GUARDED_BY(mu_) = 0;  // Append calls in progress
  int most_inside_ ABSL_GUARDED_BY(mu_) = 0;
  std::vector<int> sizes_ ABSL_GUARDED_BY(mu_);
  std::vector<std::thread::id> threads_ ABSL_GUARDED_BY(mu_);
  std::shared_ptr<const Snapshot> last_ ABSL_GUARDED_BY(mu_);
};

// Opens the store when it goes out of scope: declared after a test's write path and threads, it
// is destroyed first, so that a test that failed with the store closed still ends.
class Opener {
 public:
  explicit Opener(GateStore* store) : store_(store) {}
  ~Opener() { store_->SetOpen(true); }

 private:
  GateStore* const store_;
};

// The answers of a test's jobs, by job index: the result, the thread that answered, and the
// order in which they were answered.
class Answers {
 public:
  explicit Answers(int jobs) : results_(jobs, absl::UnknownError("not answered")), threads_(jobs) {}
  WritePath::Done For(int job) {
    return [this, job](Result r) {
      absl::MutexLock lock(&mu_);
      results_[job] = std::move(r);
      threads_[job] = std::this_thread::get_id();
      order_.push_back(job);
    };
  }
  // Whether `n` answers came (waits for them at most kPatience).
  bool AwaitCount(int n) {
    absl::MutexLock lock(&mu_);
    struct Arg {
      Answers* self;
      int n;
    } arg{this, n};
    return mu_.AwaitWithTimeout(absl::Condition(
                                    +[](Arg* a) ABSL_NO_THREAD_SAFETY_ANALYSIS {
                                      return static_cast<int>(a->self->order_.size()) >= a->n;
                                    },
                                    &arg),
                                kPatience);
  }
  int count() {
    absl::MutexLock lock(&mu_);
    return static_cast<int>(order_.size());
  }
  Result result(int job) {
    absl::MutexLock lock(&mu_);
    return results_[job];
  }
  // The answer's revision (-1: not answered or an error).
  int64_t revision(int job) {
    absl::MutexLock lock(&mu_);
    return results_[job].ok() ? (*results_[job])->revision : -1;
  }
  std::thread::id thread(int job) {
    absl::MutexLock lock(&mu_);
    return threads_[job];
  }
  std::vector<int> order() {
    absl::MutexLock lock(&mu_);
    return order_;
  }

 private:
  absl::Mutex mu_;
  std::vector<Result> results_ ABSL_GUARDED_BY(mu_);
  std::vector<std::thread::id> threads_ ABSL_GUARDED_BY(mu_);
  std::vector<int> order_ ABSL_GUARDED_BY(mu_);
};

// Runs `submit` on a thread of its own; `*thread` (if given) gets that thread's id before
// `submit` runs.
inline std::future<void> Spawn(std::function<void()> submit, std::thread::id* thread = nullptr) {
  return std::async(std::launch::async, [submit = std::move(submit), thread] {
    if (thread != nullptr) *thread = std::this_thread::get_id();
    submit();
  });
}

inline bool ReturnsSoon(std::future<void>& submitted) {
  return submitted.wait_for(absl::ToChronoSeconds(kPatience)) == std::future_status::ready;
}

}  // namespace frametree::server::write_path_testing

#endif  // FRAMETREE_TESTS_SERVICE_WRITE_PATH_TEST_UTIL_H_
