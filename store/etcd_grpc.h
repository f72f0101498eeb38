// What the etcd store needs around etcd's gRPC API: key ranges, status conversion, and the
// Watch stream.
#ifndef FRAMETREE_STORE_ETCD_GRPC_H_
#define FRAMETREE_STORE_ETCD_GRPC_H_

#include <grpcpp/grpcpp.h>

#include <deque>
#include <string>
#include <utility>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "etcd/rpc.grpc.pb.h"

namespace frametree::store::etcd {

// The end of the range of keys that start with `prefix` (etcd's prefix convention).
inline std::string PrefixEnd(std::string prefix) {
  while (!prefix.empty()) {
    if (static_cast<unsigned char>(prefix.back()) < 0xff) {
      prefix.back() = static_cast<char>(static_cast<unsigned char>(prefix.back()) + 1);
      return prefix;
    }
    prefix.pop_back();
  }
  return std::string(1, '\0');
}

// An etcd call's error as a status naming `what` failed (OK is never returned).
inline absl::Status FromGrpc(const grpc::Status& s, absl::string_view what) {
  const auto code = static_cast<absl::StatusCode>(s.error_code());
  return absl::Status(code == absl::StatusCode::kOk ? absl::StatusCode::kUnknown : code,
                      absl::StrCat("etcd ", what, ": ", s.error_message()));
}

// Whether a failed call may still have been applied (a write must then be resolved).
inline bool OutcomeUnknown(const grpc::Status& s) {
  return s.error_code() == grpc::StatusCode::UNAVAILABLE ||
         s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED ||
         s.error_code() == grpc::StatusCode::CANCELLED ||
         s.error_code() == grpc::StatusCode::UNKNOWN ||
         s.error_code() == grpc::StatusCode::INTERNAL;
}

// The Watch stream through gRPC's callback API, read by a thread that blocks on this object's
// own lock: a thread blocked in a synchronous stream's Read() polls gRPC's shared epoll set
// (gRPC 1.51) and takes the server's events with it, slowing the server's own calls.
class WatchStream final
    : public grpc::ClientBidiReactor<etcdserverpb::WatchRequest, etcdserverpb::WatchResponse> {
 public:
  // Starts the call on `ctx` (which must outlive this object) with `first` as its first message.
  WatchStream(etcdserverpb::Watch::Stub* stub, grpc::ClientContext* ctx,
              etcdserverpb::WatchRequest first)
      : ctx_(ctx), first_(std::move(first)) {
    stub->async()->Watch(ctx, this);
    StartWrite(&first_);
    StartRead(&buffer_);
    StartCall();
  }
  // Cancels the call if it is still running and waits until gRPC is done with this object.
  ~WatchStream() override {
    ctx_->TryCancel();
    done_.WaitForNotification();  // safe to destroy once notified (absl::Notification's rule)
  }

  // The next response; false once the stream has ended (then Finish() gives its status).
  bool Read(etcdserverpb::WatchResponse* out) {
    absl::MutexLock lock(&mu_);
    mu_.Await(absl::Condition(
        +[](WatchStream* w)
             ABSL_NO_THREAD_SAFETY_ANALYSIS { return !w->queue_.empty() || w->read_closed_; },
        this));
    if (queue_.empty()) return false;
    *out = std::move(queue_.front());
    queue_.pop_front();
    return true;
  }
  grpc::Status Finish() {
    done_.WaitForNotification();
    absl::MutexLock lock(&mu_);
    return status_;
  }

  void OnWriteDone(bool /*ok*/) override {}
  void OnReadDone(bool ok) override {
    {
      absl::MutexLock lock(&mu_);
      if (!ok) {
        read_closed_ = true;
        return;
      }
      queue_.push_back(std::move(buffer_));
    }
    buffer_.Clear();
    StartRead(&buffer_);
  }
  void OnDone(const grpc::Status& status) override {
    {
      absl::MutexLock lock(&mu_);
      status_ = status;
      read_closed_ = true;
    }
    done_.Notify();  // the last touch of this object by gRPC's thread
  }

 private:
  grpc::ClientContext* const ctx_;
  etcdserverpb::WatchRequest first_;
  etcdserverpb::WatchResponse buffer_;  // owned by gRPC between StartRead and OnReadDone
  absl::Mutex mu_;
  std::deque<etcdserverpb::WatchResponse> queue_ ABSL_GUARDED_BY(mu_);
  bool read_closed_ ABSL_GUARDED_BY(mu_) = false;
  grpc::Status status_ ABSL_GUARDED_BY(mu_);
  absl::Notification done_;
};

}  // namespace frametree::store::etcd

#endif  // FRAMETREE_STORE_ETCD_GRPC_H_
