#include "bench/load/echo_server.h"

#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <deque>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <utility>

#include "absl/status/status.h"
#include "bench/load/echo.grpc.pb.h"
#include "bench/load/group_log.h"
#include "server/watch_hub.h"

namespace frametree::load {
namespace {

namespace fb = frametree::bench;
using server::Watcher;
using server::WatchHub;

// The ticks published so far, each serialized once and written by every stream without a copy
// (as frametree-server writes its shared serialized events). The newest kRetained are kept: a
// stream further behind skips to the oldest kept, which shows in the run's delivered_fraction.
// Its lock, and each stream's, is a std::mutex: the baseline adds as little as it can to gRPC.
class TickLog {
 public:
  static constexpr size_t kRetained = 4096;

  // Appends the Tick of `sequence`.
  void Append(int64_t sequence) {
    fb::Tick tick;
    tick.set_sequence(sequence);
    grpc::Slice slice(tick.SerializeAsString());
    auto bytes = std::make_shared<const grpc::ByteBuffer>(&slice, 1);
    std::lock_guard<std::mutex> lock(mu_);
    ticks_.push_back(std::move(bytes));
    if (ticks_.size() > kRetained) {
      ticks_.pop_front();
      ++first_;
    }
    newest_.store(first_ + static_cast<int64_t>(ticks_.size()) - 1, std::memory_order_release);
  }
  // The index of the newest tick (0 before the first).
  int64_t newest() const { return newest_.load(std::memory_order_acquire); }
  // The oldest retained tick after `*index`, advancing `*index` to it; nullptr if none (then
  // without taking the lock: a stream whose write completes mostly finds nothing new).
  std::shared_ptr<const grpc::ByteBuffer> After(int64_t* index) {
    if (*index >= newest()) return nullptr;
    std::lock_guard<std::mutex> lock(mu_);
    const int64_t next = std::max(*index + 1, first_);
    if (next - first_ >= static_cast<int64_t>(ticks_.size())) return nullptr;
    *index = next;
    return ticks_[static_cast<size_t>(next - first_)];
  }

 private:
  std::mutex mu_;
  std::deque<std::shared_ptr<const grpc::ByteBuffer>> ticks_;  // guarded by mu_
  int64_t first_ = 1;  // the index of ticks_.front(), guarded by mu_
  std::atomic<int64_t> newest_{0};
};

// One Subscribe stream: a watcher of the hub that writes, in order, every tick published after
// it opened, one write at a time. Registered raw, as frametree-server registers WatchTransform.
class Subscriber final : public grpc::ServerWriteReactor<grpc::ByteBuffer>, public Watcher {
 public:
  Subscriber(WatchHub* hub, TickLog* log, std::string connection)
      : Watcher(std::move(connection)), hub_(hub), log_(log), last_(log->newest()) {
    StartSendInitialMetadata();
    const absl::Status added = hub_->Add(this);
    registered_ = added.ok();
    if (!registered_)
      End(grpc::Status(grpc::StatusCode::UNAVAILABLE, std::string(added.message())));
  }
  void Poke() override {
    const grpc::ByteBuffer* next = nullptr;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (ended_ || writing_ || !TakeNext()) return;
      writing_ = true;
      next = current_.get();
    }
    StartWrite(next);
  }
  void Stop(const absl::Status& status) override {
    End(grpc::Status(grpc::StatusCode::UNAVAILABLE, std::string(status.message())));
  }
  void Revalidate() override {}  // no credentials
  void OnWriteDone(bool ok) override {
    const grpc::ByteBuffer* next = nullptr;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (ended_) {  // ended while this write was in flight: End left Finish here
        writing_ = false;
        current_.reset();
        Finish(end_status_);
        return;
      }
      if (!ok || !TakeNext()) {
        writing_ = false;
        current_.reset();
        return;
      }
      next = current_.get();
    }
    StartWrite(next);
  }
  void OnCancel() override { End(grpc::Status::CANCELLED); }
  void OnDone() override {
    if (registered_) hub_->Remove(this);
    delete this;
  }

 private:
  // Makes the next tick current_, if one was published since the last (mu_ held).
  bool TakeNext() {
    std::shared_ptr<const grpc::ByteBuffer> tick = log_->After(&last_);
    if (tick == nullptr) return false;
    current_ = std::move(tick);
    return true;
  }
  // Finishes the stream once with `status`; a write may be starting (StartWrite is called after
  // the lock is released), so while one is, OnWriteDone finishes instead.
  void End(const grpc::Status& status) {
    std::lock_guard<std::mutex> lock(mu_);
    if (ended_) return;
    ended_ = true;
    end_status_ = status;
    if (!writing_) Finish(status);
  }

  WatchHub* const hub_;
  TickLog* const log_;
  bool registered_ = false;
  std::mutex mu_;
  // Guarded by mu_.
  int64_t last_;  // the index of the last tick taken
  bool writing_ = false;
  bool ended_ = false;
  grpc::Status end_status_;
  std::shared_ptr<const grpc::ByteBuffer> current_;  // being written
};

class EchoService final
    : public fb::Echo::WithRawCallbackMethod_Subscribe<fb::Echo::CallbackService> {
 public:
  // The hub admits every stream: the baseline has no --max_watchers to enforce.
  EchoService(int fanout_threads, std::unique_ptr<GroupLog> log)
      : hub_(std::numeric_limits<int>::max(), fanout_threads), log_(std::move(log)) {}
  // Ends every Subscribe stream, as frametree-server ends its watches before it shuts down.
  void StopStreams() { hub_.ShutdownAll(); }

  grpc::ServerUnaryReactor* Empty(grpc::CallbackServerContext* context, const fb::Empty*,
                                  fb::Empty*) override {
    grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
    reactor->Finish(grpc::Status::OK);
    return reactor;
  }
  grpc::ServerUnaryReactor* EchoDoubles(grpc::CallbackServerContext* context,
                                        const fb::Doubles* request,
                                        fb::Doubles* response) override {
    *response->mutable_values() = request->values();
    grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
    reactor->Finish(grpc::Status::OK);
    return reactor;
  }
  grpc::ServerWriteReactor<grpc::ByteBuffer>* Subscribe(grpc::CallbackServerContext* context,
                                                        const grpc::ByteBuffer*) override {
    return new Subscriber(&hub_, &ticks_, context->peer());
  }
  // As a PutFrames commit wakes frametree-server's watches: the tick is logged, then the hub
  // pokes every stream before the call is answered.
  grpc::ServerUnaryReactor* Publish(grpc::CallbackServerContext* context, const fb::Tick* request,
                                    fb::Empty*) override {
    ticks_.Append(request->sequence());
    hub_.NotifyAll();
    grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
    reactor->Finish(grpc::Status::OK);
    return reactor;
  }
  grpc::ServerUnaryReactor* Append(grpc::CallbackServerContext* context,
                                   const fb::AppendRequest* request, fb::Empty*) override {
    grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
    if (!request->sync()) {
      reactor->Finish(grpc::Status::OK);
    } else if (log_ == nullptr) {
      reactor->Finish(grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                                   "the echo server has no log (--echo_log_dir)"));
    } else {
      log_->Submit(request->payload(), reactor);
    }
    return reactor;
  }

 private:
  TickLog ticks_;
  WatchHub hub_;
  std::unique_ptr<GroupLog> log_;
};

}  // namespace

int RunEchoServer(int fanout_threads, const std::string& log_dir) {
  std::unique_ptr<GroupLog> log;
  if (!log_dir.empty()) {
    log = GroupLog::Open(log_dir);
    if (log == nullptr) return 1;
  }
  EchoService service(fanout_threads, std::move(log));
  grpc::ServerBuilder builder;
  builder.RegisterService(&service);
  // The same settings as frametree-server (server/server.cc, defaults of server_main.cc).
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, 30000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 10000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 10000);
  builder.SetMaxReceiveMessageSize(64 << 20);
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr) return 1;
  std::printf("PORT %d\n", port);
  std::fflush(stdout);
  char buf[64];
  while (read(0, buf, sizeof buf) > 0) {
  }
  service.StopStreams();
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(200));
  return 0;
}

}  // namespace frametree::load
