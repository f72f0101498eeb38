#include "bench/load/echo_server.h"

#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <deque>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "bench/load/echo.grpc.pb.h"
#include "bench/load/group_log.h"
#include "server/fan_out_pool.h"

namespace frametree::load {
namespace {

namespace fb = frametree::bench;

class Subscriber;

class Hub {
 public:
  explicit Hub(int fanout_threads) : pool_(std::max(1, fanout_threads)) {}
  void Add(Subscriber* s) {
    std::lock_guard<std::mutex> lock(mu_);
    subscribers_.insert(s);
    parts_dirty_ = true;
  }
  // Waits until no Publish walk that may still reach `s` is running, so that OnDone may
  // delete it. Never called from a walk's own thread: gRPC runs the OnDone of a reactor of
  // ours (not inlineable) on its executor (ServerCallbackCall::ScheduleOnDone), never inside
  // a StartWrite.
  void Remove(Subscriber* s) {
    std::unique_lock<std::mutex> lock(mu_);
    subscribers_.erase(s);
    parts_dirty_ = true;
    walk_done_.wait(lock, [this] { return !walking_; });
  }
  void Publish(int64_t sequence);

 private:
  // As frametree-server's watch hub: whole connections per thread, about equal parts.
  void Partition();
  // By connection, as frametree-server orders its watch streams (server/service.cc).
  struct ByConnection {
    bool operator()(const Subscriber* a, const Subscriber* b) const;
  };
  std::mutex publish_mu_;  // one Publish walk at a time (held without mu_)
  std::mutex mu_;
  std::condition_variable walk_done_;
  bool walking_ = false;  // a Publish walks ordered_ without mu_
  std::set<Subscriber*, ByConnection> subscribers_;
  // Written under mu_ by Publish (holding publish_mu_), read by its walk without mu_.
  std::vector<Subscriber*> ordered_;
  std::vector<std::pair<size_t, size_t>> parts_;
  bool parts_dirty_ = true;
  frametree::server::FanOutPool pool_;  // the watch hub's own fan-out threads
};

// Subscribe is registered raw, as frametree-server registers WatchTransform: a Publish
// serializes its Tick once and every stream writes the same bytes.
class Subscriber final : public grpc::ServerWriteReactor<grpc::ByteBuffer> {
 public:
  Subscriber(Hub* hub, std::string connection) : connection(std::move(connection)), hub_(hub) {
    hub_->Add(this);
    StartSendInitialMetadata();
  }
  // `tick` is shared by every stream and written without a copy, as frametree-server writes
  // its shared serialized events (a grpc::ByteBuffer copy is a call into gRPC core).
  void Push(const std::shared_ptr<const grpc::ByteBuffer>& tick) {
    const grpc::ByteBuffer* next = nullptr;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (finished_) return;
      queue_.push_back(tick);
      if (writing_) return;
      writing_ = true;
      current_ = std::move(queue_.front());
      queue_.pop_front();
      next = current_.get();
    }
    StartWrite(next);
  }
  void OnWriteDone(bool ok) override {
    const grpc::ByteBuffer* next = nullptr;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (finished_) {  // cancelled while this write was in flight: OnCancel left Finish here
        writing_ = false;
        current_.reset();
        Finish(grpc::Status::CANCELLED);
        return;
      }
      if (!ok || queue_.empty()) {
        writing_ = false;
        current_.reset();
        return;
      }
      current_ = std::move(queue_.front());
      queue_.pop_front();
      next = current_.get();
    }
    StartWrite(next);
  }
  void OnCancel() override {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_) return;
    finished_ = true;
    // A write may be starting (StartWrite is called after the lock is released): Finish only
    // once it is done, never before a StartWrite.
    if (!writing_) Finish(grpc::Status::CANCELLED);
  }
  void OnDone() override {
    hub_->Remove(this);
    delete this;
  }
  const std::string connection;  // the client's address (one per connection)

 private:
  Hub* hub_;
  std::mutex mu_;
  std::deque<std::shared_ptr<const grpc::ByteBuffer>> queue_;
  bool writing_ = false;
  bool finished_ = false;  // cancelled (Finish is left to OnWriteDone while writing_)
  std::shared_ptr<const grpc::ByteBuffer> current_;  // being written
};

bool Hub::ByConnection::operator()(const Subscriber* a, const Subscriber* b) const {
  if (a->connection != b->connection) return a->connection < b->connection;
  return a < b;
}

void Hub::Partition() {
  ordered_.assign(subscribers_.begin(), subscribers_.end());
  parts_.clear();
  const size_t n = ordered_.size();
  const size_t threads = static_cast<size_t>(pool_.threads());
  size_t begin = 0;
  for (size_t t = 1; t < threads && begin < n; ++t) {
    const size_t ideal = begin + (n - begin) / (threads - t + 1);
    auto distance = [ideal](size_t i) { return i > ideal ? i - ideal : ideal - i; };
    size_t end = n;
    for (size_t i = begin + 1; i < n; ++i) {
      if (ordered_[i - 1]->connection == ordered_[i]->connection) continue;
      if (end == n || distance(i) < distance(end)) end = i;
      if (i >= ideal) break;
    }
    if (end == n) break;
    parts_.emplace_back(begin, end);
    begin = end;
  }
  if (begin < n || parts_.empty()) parts_.emplace_back(begin, n);
  parts_dirty_ = false;
}

void Hub::Publish(int64_t sequence) {
  fb::Tick tick;
  tick.set_sequence(sequence);
  grpc::Slice slice(tick.SerializeAsString());
  const auto bytes = std::make_shared<const grpc::ByteBuffer>(&slice, 1);
  // As frametree-server's watch hub, the walk runs without the registry's lock: a StartWrite
  // made here can run the handler of a new Subscribe call inline, which calls Add.
  std::lock_guard<std::mutex> walk(publish_mu_);
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (parts_dirty_) Partition();
    walking_ = true;
  }
  pool_.Run(static_cast<int>(parts_.size()), [this, &bytes](int part) {
    for (size_t i = parts_[part].first; i < parts_[part].second; ++i) ordered_[i]->Push(bytes);
  });
  {
    std::lock_guard<std::mutex> lock(mu_);
    walking_ = false;
  }
  walk_done_.notify_all();
}

class EchoService final
    : public fb::Echo::WithRawCallbackMethod_Subscribe<fb::Echo::CallbackService> {
 public:
  EchoService(int fanout_threads, std::unique_ptr<GroupLog> log)
      : hub_(fanout_threads), log_(std::move(log)) {}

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
    return new Subscriber(&hub_, context->peer());
  }
  grpc::ServerUnaryReactor* Publish(grpc::CallbackServerContext* context, const fb::Tick* request,
                                    fb::Empty*) override {
    hub_.Publish(request->sequence());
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
  Hub hub_;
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
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(200));
  return 0;
}

}  // namespace frametree::load
