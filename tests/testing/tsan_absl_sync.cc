// ThreadSanitizer builds only (FRAMETREE_TSAN): makes the synchronization of Debian's
// uninstrumented Abseil visible to TSan. absl::Mutex, absl::CondVar and absl::Notification live
// in libabsl_synchronization.so, built without TSan's annotations, so TSan sees neither their
// locks nor their waits and reports every access they order as a race (in frametree's write
// path and watch hub, and in gRPC, which locks absl::Mutex too). The executable's definitions
// below take precedence over the library's (ELF interposition); each calls the library's own
// function and tells TSan the happens-before edge it makes: unlock and notify release, lock and
// the end of a wait acquire. Reader locks are modelled as exclusive ones, which can only hide a
// race between two readers, never invent one.
#include <dlfcn.h>

#include <cstdio>
#include <cstdlib>

#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "absl/time/time.h"

extern "C" {
void __tsan_acquire(void* addr);
void __tsan_release(void* addr);
}

namespace {

// The library's definition of the symbol (mangled for Debian 12's Abseil, namespace debian3).
template <typename Fn>
Fn Real(const char* symbol) {
  void* p = dlsym(RTLD_NEXT, symbol);
  if (p == nullptr) {
    std::fprintf(stderr, "tsan_absl_sync: %s not found in the loaded Abseil\n", symbol);
    std::abort();
  }
  return reinterpret_cast<Fn>(p);
}

void Acquire(const void* p) { __tsan_acquire(const_cast<void*>(p)); }
void Release(const void* p) { __tsan_release(const_cast<void*>(p)); }

// The mutex this thread is inside a call of (Lock, Unlock, Await...): Abseil evaluates a
// waiter's condition under that mutex, in the waiter's thread or in whichever thread unlocks.
thread_local const void* t_inside = nullptr;
class Inside {
 public:
  explicit Inside(const void* mu) : outer_(t_inside) { t_inside = mu; }
  ~Inside() { t_inside = outer_; }
  Inside(const Inside&) = delete;
  Inside& operator=(const Inside&) = delete;

 private:
  const void* outer_;
};

}  // namespace

namespace absl {
ABSL_NAMESPACE_BEGIN

// Declares `real`, the library's function, and marks this thread inside a call on `mu`.
#define FRAMETREE_REAL(mu, type, symbol) \
  const Inside frametree_inside(mu);     \
  static const auto real = Real<type>(symbol)

void Mutex::Lock() {
  FRAMETREE_REAL(this, void (*)(Mutex*), "_ZN4absl7debian35Mutex4LockEv");
  real(this);
  Acquire(this);
}
void Mutex::ReaderLock() {
  FRAMETREE_REAL(this, void (*)(Mutex*), "_ZN4absl7debian35Mutex10ReaderLockEv");
  real(this);
  Acquire(this);
}
bool Mutex::TryLock() {
  FRAMETREE_REAL(this, bool (*)(Mutex*), "_ZN4absl7debian35Mutex7TryLockEv");
  const bool locked = real(this);
  if (locked) Acquire(this);
  return locked;
}
bool Mutex::ReaderTryLock() {
  FRAMETREE_REAL(this, bool (*)(Mutex*), "_ZN4absl7debian35Mutex13ReaderTryLockEv");
  const bool locked = real(this);
  if (locked) Acquire(this);
  return locked;
}
void Mutex::Unlock() {
  FRAMETREE_REAL(this, void (*)(Mutex*), "_ZN4absl7debian35Mutex6UnlockEv");
  Release(this);
  real(this);
}
void Mutex::ReaderUnlock() {
  FRAMETREE_REAL(this, void (*)(Mutex*), "_ZN4absl7debian35Mutex12ReaderUnlockEv");
  Release(this);
  real(this);
}

// The conditional forms: the waiter's condition may be evaluated by whichever thread unlocks,
// so the waiter releases before it waits (what it wrote, the condition's state among it, is
// then ordered before the evaluation) and acquires once it holds the lock again.
void Mutex::LockWhen(const Condition& cond) {
  FRAMETREE_REAL(this, void (*)(Mutex*, const Condition&),
                 "_ZN4absl7debian35Mutex8LockWhenERKNS0_9ConditionE");
  Release(this);
  real(this, cond);
  Acquire(this);
}
void Mutex::ReaderLockWhen(const Condition& cond) {
  FRAMETREE_REAL(this, void (*)(Mutex*, const Condition&),
                 "_ZN4absl7debian35Mutex14ReaderLockWhenERKNS0_9ConditionE");
  Release(this);
  real(this, cond);
  Acquire(this);
}
bool Mutex::LockWhenWithTimeout(const Condition& cond, Duration timeout) {
  FRAMETREE_REAL(this, bool (*)(Mutex*, const Condition&, Duration),
                 "_ZN4absl7debian35Mutex19LockWhenWithTimeoutERKNS0_9ConditionENS0_8DurationE");
  Release(this);
  const bool r = real(this, cond, timeout);
  Acquire(this);
  return r;
}
bool Mutex::LockWhenWithDeadline(const Condition& cond, Time deadline) {
  FRAMETREE_REAL(this, bool (*)(Mutex*, const Condition&, Time),
                 "_ZN4absl7debian35Mutex20LockWhenWithDeadlineERKNS0_9ConditionENS0_4TimeE");
  Release(this);
  const bool r = real(this, cond, deadline);
  Acquire(this);
  return r;
}
bool Mutex::ReaderLockWhenWithTimeout(const Condition& cond, Duration timeout) {
  FRAMETREE_REAL(
      this, bool (*)(Mutex*, const Condition&, Duration),
      "_ZN4absl7debian35Mutex25ReaderLockWhenWithTimeoutERKNS0_9ConditionENS0_8DurationE");
  Release(this);
  const bool r = real(this, cond, timeout);
  Acquire(this);
  return r;
}
bool Mutex::ReaderLockWhenWithDeadline(const Condition& cond, Time deadline) {
  FRAMETREE_REAL(this, bool (*)(Mutex*, const Condition&, Time),
                 "_ZN4absl7debian35Mutex26ReaderLockWhenWithDeadlineERKNS0_9ConditionENS0_4TimeE");
  Release(this);
  const bool r = real(this, cond, deadline);
  Acquire(this);
  return r;
}
void Mutex::Await(const Condition& cond) {
  FRAMETREE_REAL(this, void (*)(Mutex*, const Condition&),
                 "_ZN4absl7debian35Mutex5AwaitERKNS0_9ConditionE");
  Release(this);
  real(this, cond);
  Acquire(this);
}
bool Mutex::AwaitWithTimeout(const Condition& cond, Duration timeout) {
  FRAMETREE_REAL(this, bool (*)(Mutex*, const Condition&, Duration),
                 "_ZN4absl7debian35Mutex16AwaitWithTimeoutERKNS0_9ConditionENS0_8DurationE");
  Release(this);
  const bool r = real(this, cond, timeout);
  Acquire(this);
  return r;
}
bool Mutex::AwaitWithDeadline(const Condition& cond, Time deadline) {
  FRAMETREE_REAL(this, bool (*)(Mutex*, const Condition&, Time),
                 "_ZN4absl7debian35Mutex17AwaitWithDeadlineERKNS0_9ConditionENS0_4TimeE");
  Release(this);
  const bool r = real(this, cond, deadline);
  Acquire(this);
  return r;
}

void CondVar::Wait(Mutex* mu) {
  FRAMETREE_REAL(mu, void (*)(CondVar*, Mutex*), "_ZN4absl7debian37CondVar4WaitEPNS0_5MutexE");
  Release(mu);
  real(this, mu);
  Acquire(mu);
}
bool CondVar::WaitWithTimeout(Mutex* mu, Duration timeout) {
  FRAMETREE_REAL(mu, bool (*)(CondVar*, Mutex*, Duration),
                 "_ZN4absl7debian37CondVar15WaitWithTimeoutEPNS0_5MutexENS0_8DurationE");
  Release(mu);
  const bool r = real(this, mu, timeout);
  Acquire(mu);
  return r;
}
bool CondVar::WaitWithDeadline(Mutex* mu, Time deadline) {
  FRAMETREE_REAL(mu, bool (*)(CondVar*, Mutex*, Time),
                 "_ZN4absl7debian37CondVar16WaitWithDeadlineEPNS0_5MutexENS0_4TimeE");
  Release(mu);
  const bool r = real(this, mu, deadline);
  Acquire(mu);
  return r;
}

// Abseil evaluates a condition only under the mutex waited on, in a call on it: what the
// condition reads was written by earlier holders, which released on unlocking, and the reads
// are released in turn (a waiter's own evaluation comes after the release of its Await).
bool Condition::Eval() const {
  static const auto real = Real<bool (*)(const Condition*)>("_ZNK4absl7debian39Condition4EvalEv");
  const void* mu = t_inside;
  if (mu != nullptr) Acquire(mu);
  const bool r = real(this);
  if (mu != nullptr) Release(mu);
  return r;
}

// HasBeenNotified() is inline (an acquire load TSan sees); Notify's store is not.
void Notification::Notify() {
  FRAMETREE_REAL(nullptr, void (*)(Notification*), "_ZN4absl7debian312Notification6NotifyEv");
  Release(this);
  real(this);
}
void Notification::WaitForNotification() const {
  FRAMETREE_REAL(nullptr, void (*)(const Notification*),
                 "_ZNK4absl7debian312Notification19WaitForNotificationEv");
  real(this);
  Acquire(this);
}
bool Notification::WaitForNotificationWithTimeout(Duration timeout) const {
  FRAMETREE_REAL(nullptr, bool (*)(const Notification*, Duration),
                 "_ZNK4absl7debian312Notification30WaitForNotificationWithTimeoutENS0_8DurationE");
  const bool r = real(this, timeout);
  if (r) Acquire(this);
  return r;
}
bool Notification::WaitForNotificationWithDeadline(Time deadline) const {
  FRAMETREE_REAL(nullptr, bool (*)(const Notification*, Time),
                 "_ZNK4absl7debian312Notification31WaitForNotificationWithDeadlineENS0_4TimeE");
  const bool r = real(this, deadline);
  if (r) Acquire(this);
  return r;
}

#undef FRAMETREE_REAL

ABSL_NAMESPACE_END
}  // namespace absl
