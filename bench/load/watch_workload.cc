#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include "absl/time/clock.h"
#include "bench/load/calls.h"
#include "bench/load/chain.h"
#include "bench/load/clock.h"
#include "bench/load/flags.h"
#include "bench/load/loops.h"
#include "bench/load/repeats.h"
#include "bench/load/workloads.h"
#include "client/client.h"
#include "client/mirror.h"

namespace frametree::load {
namespace {

template <class Event>
class StreamReader final : public grpc::ClientReadReactor<Event> {
 public:
  using KeyFn = int64_t (*)(const Event&);
  explicit StreamReader(KeyFn key) : key_(key) { received_.reserve(4096); }
  void Begin() {
    this->StartRead(&event_);
    this->StartCall();
  }
  void OnReadInitialMetadataDone(bool) override { ready_.store(true); }
  void OnReadDone(bool ok) override {
    if (!ok) return;
    received_.push_back({key_(event_), NowNs()});
    ready_.store(true);
    this->StartRead(&event_);
  }
  void OnDone(const grpc::Status& status) override {
    std::lock_guard<std::mutex> lock(mu_);
    status_ = status;
    done_ = true;
    cv_.notify_all();
  }
  void Await() {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [this] { return done_; });
  }
  grpc::ClientContext context;
  bool ready() const { return ready_.load(); }
  // (key, receive time), in order; read only after Await().
  const std::vector<std::pair<int64_t, int64_t>>& received() const { return received_; }

 private:
  KeyFn key_;
  Event event_;
  std::atomic<bool> ready_{false};
  std::vector<std::pair<int64_t, int64_t>> received_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool done_ = false;
  grpc::Status status_;
};

// Fans `streams` readers over the connections `open` picks, runs `publish(i)` (which returns the
// key of the event it causes and records its send time) at `rate` for the window, then measures
// publish-send → event-receive for every (stream, event).
template <class Event>
json RunFanOut(int streams, double rate, const std::function<void(StreamReader<Event>*, int)>& open,
               typename StreamReader<Event>::KeyFn key,
               const std::function<bool(int64_t i, int64_t* key, int64_t* commit_wall)>& publish) {
  std::vector<std::unique_ptr<StreamReader<Event>>> readers;
  for (int i = 0; i < streams; ++i) {
    readers.push_back(std::make_unique<StreamReader<Event>>(key));
    open(readers.back().get(), i);
  }
  const int64_t ready_deadline = NowNs() + 10'000'000'000;
  for (auto& r : readers) {
    while (!r->ready() && NowNs() < ready_deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  const int64_t wall_minus_steady = WallNs() - NowNs();
  const Window w = NextWindow();
  std::map<int64_t, std::pair<int64_t, int64_t>> sent;  // key -> (send steady, commit wall)
  int64_t publish_errors = 0;
  const double period_ns = 1e9 / rate;
  const int64_t t0 = NowNs();
  for (int64_t i = 0;; ++i) {
    const int64_t due = t0 + static_cast<int64_t>(static_cast<double>(i) * period_ns);
    if (due >= w.end) break;
    SleepUntilNs(due);
    const int64_t send = NowNs();
    int64_t k = 0, commit_wall = 0;
    if (!publish(i, &k, &commit_wall)) {
      ++publish_errors;
      continue;
    }
    if (send >= w.begin) sent[k] = {send, commit_wall};
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  for (auto& r : readers) r->context.TryCancel();
  for (auto& r : readers) r->Await();
  std::vector<int64_t> send_to_receive, commit_to_receive;
  // A stream may coalesce (WatchTransform sends the newest revision when it falls behind):
  // the streams that ended up with the last commit of the window are counted apart.
  const int64_t last_key = sent.empty() ? 0 : sent.rbegin()->first;
  int64_t streams_up_to_date = 0;
  for (auto& r : readers) {
    int64_t newest = -1;
    for (const auto& [k, received_ns] : r->received()) newest = std::max(newest, k);
    if (!sent.empty() && newest >= last_key) ++streams_up_to_date;
    for (const auto& [k, received_ns] : r->received()) {
      auto it = sent.find(k);
      if (it == sent.end()) continue;
      send_to_receive.push_back(received_ns - it->second.first);
      if (it->second.second != 0) {
        commit_to_receive.push_back(received_ns + wall_minus_steady - it->second.second);
      }
    }
  }
  json j;
  j["streams"] = streams;
  j["commits"] = sent.size();
  j["commits_per_s"] = rate;
  j["publish_errors"] = publish_errors;
  const double expected = static_cast<double>(sent.size()) * streams;
  j["delivered_fraction"] =
      expected > 0 ? static_cast<double>(send_to_receive.size()) / expected : 0.0;
  j["streams_with_last_commit"] = streams_up_to_date;
  j["events_per_s"] =
      static_cast<double>(send_to_receive.size()) / (static_cast<double>(w.end - w.begin) * 1e-9);
  j["p50_us"] = Percentile(send_to_receive, 0.5) * 1e-3;
  j["p90_us"] = Percentile(send_to_receive, 0.9) * 1e-3;
  j["p99_us"] = Percentile(send_to_receive, 0.99) * 1e-3;
  if (!commit_to_receive.empty()) {
    j["commit_to_delivery_p50_us"] = Percentile(commit_to_receive, 0.5) * 1e-3;
    j["commit_to_delivery_p99_us"] = Percentile(commit_to_receive, 0.99) * 1e-3;
  }
  return j;
}

int64_t WatchKey(const ft::WatchTransformEvent& e) {
  return e.has_value() ? e.value().revision() : -1;
}
int64_t TickKey(const fb::Tick& t) { return t.sequence(); }

// The baseline of the fan-out runs: Echo.Publish at `rate` to `streams` Echo.Subscribe streams
// spread over `stubs` (one connection each).
json EchoFanOut(Env& env, const std::vector<std::unique_ptr<fb::Echo::Stub>>& stubs, int streams,
                double rate) {
  const fb::Empty empty;
  return RunFanOut<fb::Tick>(
      streams, rate,
      [&](StreamReader<fb::Tick>* r, int i) {
        stubs[i % stubs.size()]->async()->Subscribe(&r->context, &empty, r);
        r->Begin();
      },
      &TickKey,
      [&](int64_t i, int64_t* key, int64_t*) {
        fb::Tick tick;
        tick.set_sequence(i + 1);
        grpc::ClientContext context;
        fb::Empty response;
        if (!env.echo_stub->Publish(&context, tick, &response).ok()) return false;
        *key = i + 1;
        return true;
      });
}

}  // namespace

json WatchWorkload(Env& env) {
  const int streams = absl::GetFlag(FLAGS_watch_streams);
  const double rate = absl::GetFlag(FLAGS_watch_rate);
  std::vector<std::shared_ptr<grpc::Channel>> service_channels, echo_channels;
  std::vector<std::unique_ptr<ft::FrameTree::Stub>> service_stubs;
  std::vector<std::unique_ptr<fb::Echo::Stub>> echo_stubs;
  const int connections = std::max(1, absl::GetFlag(FLAGS_watch_connections));
  for (int c = 0; c < connections; ++c) {
    service_channels.push_back(Connect(env.target, 100 + c));
    service_stubs.push_back(ft::FrameTree::NewStub(service_channels.back()));
    echo_channels.push_back(Connect(env.echo, 100 + c));
    echo_stubs.push_back(fb::Echo::NewStub(echo_channels.back()));
  }
  ft::WatchTransformRequest watch;
  *watch.mutable_lookup() = ChainLookup(kChainDepth, 0);
  auto run_service = [&] {
    return RunFanOut<ft::WatchTransformEvent>(
        streams, rate,
        [&](StreamReader<ft::WatchTransformEvent>* r, int i) {
          service_stubs[i % connections]->async()->WatchTransform(&r->context, &watch, r);
          r->Begin();
        },
        &WatchKey,
        [&](int64_t i, int64_t* key, int64_t* commit_wall) {
          ft::PutFramesRequest put;
          AddSampleUpsert(&put, Link(kChainDepth / 2), Link(kChainDepth / 2 - 1),
                          0.5 * (kChainDepth / 2) + 1e-4 * static_cast<double>(i + 1));
          grpc::ClientContext context;
          ft::PutFramesResponse response;
          if (!env.service->PutFrames(&context, put, &response).ok()) return false;
          *key = response.revision();
          *commit_wall =
              response.commit_time().seconds() * 1'000'000'000 + response.commit_time().nanos();
          return true;
        });
  };
  auto run_echo = [&] { return EchoFanOut(env, echo_stubs, streams, rate); };
  // --repeats runs of each side, alternately (the echo first in odd repeats); each side's run
  // with the median p99 is kept (the service's by commit-to-delivery p99, the figure judged).
  const auto [services, echoes] = Alternately(run_service, run_echo, /*alternate=*/true);
  for (size_t i = 0; i < services.size(); ++i) {
    std::fprintf(stderr, "watch x%d: p99 %.0f us (commit->delivery p99 %.0f us) vs echo %.0f us\n",
                 streams, services[i]["p99_us"].get<double>(),
                 services[i].value("commit_to_delivery_p99_us", 0.0),
                 echoes[i]["p99_us"].get<double>());
  }
  // Without commit times (no field in any run) the median is taken on send-to-receive p99.
  const json service = MedianRun(services, services[0].contains("commit_to_delivery_p99_us")
                                               ? "commit_to_delivery_p99_us"
                                               : "p99_us");
  const json echo = MedianRun(echoes, "p99_us");
  return {{"service", service},
          {"echo", echo},
          {"repeats", services.size()},
          {"service_commit_to_delivery_p99_each_repeat",
           EachRun(services, "commit_to_delivery_p99_us")},
          {"echo_p99_each_repeat", EachRun(echoes, "p99_us")},
          {"connections", connections},
          {"baseline", "Echo.Publish fanned out to as many Echo.Subscribe streams"},
          {"ratio_field", "p99_us"},
          {"ratio", Ratio(service, echo, "p99_us")}};
}

json MirrorWorkload(Env& env) {
  const int mirrors = absl::GetFlag(FLAGS_watch_streams);
  const double rate = absl::GetFlag(FLAGS_watch_rate);
  const int connections = std::max(1, absl::GetFlag(FLAGS_watch_connections));
  std::vector<std::unique_ptr<Client>> clients;
  std::vector<std::shared_ptr<grpc::Channel>> echo_channels;
  std::vector<std::unique_ptr<fb::Echo::Stub>> echo_stubs;
  for (int c = 0; c < connections; ++c) {
    clients.push_back(Client::FromChannel(Connect(env.target, 200 + c)));
    echo_channels.push_back(Connect(env.echo, 200 + c));
    echo_stubs.push_back(fb::Echo::NewStub(echo_channels.back()));
  }
  // Commit -> visible in each mirror (its on_revision, right after the revision is published
  // for its readers), beside Echo.Publish fanned out to as many Subscribe streams.
  auto run_service = [&] {
    std::vector<std::vector<std::pair<int64_t, int64_t>>> seen(mirrors);
    for (auto& s : seen) s.reserve(4096);
    std::vector<std::unique_ptr<Mirror>> copies;
    for (int i = 0; i < mirrors; ++i) {
      MirrorOptions options;
      options.on_revision = [&seen, i](int64_t revision) {
        seen[i].push_back({revision, NowNs()});
      };
      copies.push_back(Mirror::Start(*clients[i % connections], options));
    }
    int64_t synced = 0;
    for (auto& m : copies) {
      synced += m->WaitUntilSynced(absl::Now() + absl::Seconds(30)).ok() ? 1 : 0;
    }
    const Window w = NextWindow();
    std::map<int64_t, int64_t> sent;  // revision -> send time
    int64_t publish_errors = 0;
    const double period_ns = 1e9 / rate;
    const int64_t t0 = NowNs();
    for (int64_t i = 0;; ++i) {
      const int64_t due = t0 + static_cast<int64_t>(static_cast<double>(i) * period_ns);
      if (due >= w.end) break;
      SleepUntilNs(due);
      const int64_t send = NowNs();
      ft::PutFramesRequest put;
      AddSampleUpsert(&put, Link(kChainDepth / 2), Link(kChainDepth / 2 - 1),
                      0.5 * (kChainDepth / 2) + 1e-4 * static_cast<double>(i + 1));
      grpc::ClientContext context;
      ft::PutFramesResponse response;
      if (!env.service->PutFrames(&context, put, &response).ok()) {
        ++publish_errors;
        continue;
      }
      if (send >= w.begin) sent[response.revision()] = send;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    copies.clear();  // joins their threads: `seen` is complete
    std::vector<int64_t> send_to_visible;
    for (const auto& s : seen) {
      for (const auto& [revision, at] : s) {
        auto it = sent.find(revision);
        if (it != sent.end()) send_to_visible.push_back(at - it->second);
      }
    }
    json j;
    j["streams"] = mirrors;
    j["synced"] = synced;
    j["commits"] = sent.size();
    j["commits_per_s"] = rate;
    j["publish_errors"] = publish_errors;
    const double expected = static_cast<double>(sent.size()) * mirrors;
    j["delivered_fraction"] =
        expected > 0 ? static_cast<double>(send_to_visible.size()) / expected : 0.0;
    j["p50_us"] = Percentile(send_to_visible, 0.5) * 1e-3;
    j["p90_us"] = Percentile(send_to_visible, 0.9) * 1e-3;
    j["p99_us"] = Percentile(send_to_visible, 0.99) * 1e-3;
    return j;
  };
  auto run_echo = [&] { return EchoFanOut(env, echo_stubs, mirrors, rate); };
  const auto [services, echoes] = Alternately(run_service, run_echo, /*alternate=*/true);
  for (size_t i = 0; i < services.size(); ++i) {
    std::fprintf(stderr, "mirror x%d: p99 %.0f us vs echo %.0f us\n", mirrors,
                 services[i]["p99_us"].get<double>(), echoes[i]["p99_us"].get<double>());
  }
  const json service = MedianRun(services, "p99_us");
  const json echo = MedianRun(echoes, "p99_us");
  return {{"service", service},
          {"echo", echo},
          {"repeats", services.size()},
          {"service_p99_each_repeat", EachRun(services, "p99_us")},
          {"echo_p99_each_repeat", EachRun(echoes, "p99_us")},
          {"connections", connections},
          {"baseline", "Echo.Publish fanned out to as many Echo.Subscribe streams"},
          {"ratio_field", "p99_us"},
          {"ratio", Ratio(service, echo, "p99_us")}};
}

}  // namespace frametree::load
