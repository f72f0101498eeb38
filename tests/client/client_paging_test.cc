// frametree::Client over big trees: ListFrames reads every page of a listing (one result, one
// revision), and WatchTree hands a snapshot sent in parts to its callback as one event; a
// stream that breaks in the middle of a snapshot starts it again, delivering nothing of the
// broken one. The last against a scripted WatchTree server, which breaks the stream on cue.
#include <grpcpp/grpcpp.h>

#include <atomic>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "client/client.h"
#include "gtest/gtest.h"
#include "server/server.h"
#include "wire/metadata.h"

namespace frametree {
namespace {

std::unique_ptr<server::Server> StartServer() {
  server::ServerOptions options;
  options.listen_address = "127.0.0.1:0";
  options.service.ttl_sweep_interval = absl::ZeroDuration();
  auto server = server::Server::Start(options);
  EXPECT_TRUE(server.ok()) << server.status();
  return server.ok() ? *std::move(server) : nullptr;
}

std::unique_ptr<Client> ClientFor(int port) {
  auto client = Client::Connect(absl::StrCat("127.0.0.1:", port));
  EXPECT_TRUE(client.ok());
  return *std::move(client);
}

// world, then `groups` frames g<i> under it with `leaves` leaves g<i>/l<j> each.
int64_t PutTree(Client& client, int groups, int leaves) {
  WriteBatch batch;
  int64_t revision = 0;
  auto put = [&](std::string name, std::string parent, double x) {
    PutFrame op;
    op.name = std::move(name);
    op.parent = std::move(parent);
    op.poses.push_back(PoseInput{std::nullopt, RigidTransform::FromRotationTranslation(
                                                   Quaternion::Identity(), Vector3(x, 0, 0))});
    batch.ops.push_back(std::move(op));
  };
  put("world", "", 0);
  for (int g = 0; g < groups; ++g) {
    put(absl::StrCat("g", g), "world", g);
    for (int l = 0; l < leaves; ++l) put(absl::StrCat("g", g, "/l", l), absl::StrCat("g", g), l);
    if (batch.ops.size() > 9'000) {
      auto result = client.PutFrames(batch);
      EXPECT_TRUE(result.ok()) << result.status();
      revision = result.ok() ? result->revision : 0;
      batch.ops.clear();
    }
  }
  if (!batch.ops.empty()) {
    auto result = client.PutFrames(batch);
    EXPECT_TRUE(result.ok()) << result.status();
    revision = result.ok() ? result->revision : 0;
  }
  return revision;
}

int64_t ListFramesCalls(Client& client) {
  absl::StatusOr<ServerStats> stats = client.GetStats();
  EXPECT_TRUE(stats.ok()) << stats.status();
  if (!stats.ok()) return 0;
  for (const MethodStats& m : stats->methods) {
    if (m.method == "ListFrames") return m.calls;
  }
  return 0;
}

// 25,001 frames: three pages of at most 10,000, one result of the first page's revision with
// every frame, parents first.
TEST(ClientPagingTest, ListFramesReadsEveryPage) {
  auto server = StartServer();
  auto client = ClientFor(server->port());
  const int64_t revision = PutTree(*client, 250, 99);
  ASSERT_GT(revision, 0);
  const int64_t calls_before = ListFramesCalls(*client);
  absl::StatusOr<FrameList> list = client->ListFrames();
  ASSERT_TRUE(list.ok()) << list.status();
  EXPECT_EQ(list->revision, revision);
  ASSERT_EQ(list->frames.size(), 25'001u);
  std::map<std::string, int> seen;
  for (const FrameInfo& frame : list->frames) {
    EXPECT_TRUE(frame.parent.empty() || seen.contains(frame.parent)) << frame.name;
    EXPECT_TRUE(seen.emplace(frame.name, 1).second) << frame.name;
  }
  EXPECT_EQ(ListFramesCalls(*client) - calls_before, 3);
  // A subtree, and an old revision, alike.
  absl::StatusOr<FrameList> subtree = client->ListFrames("g7", revision);
  ASSERT_TRUE(subtree.ok()) << subtree.status();
  EXPECT_EQ(subtree->frames.size(), 100u);
}

// 2,501 frames: the snapshot comes in three parts, the callback sees one event with them all,
// then the change.
TEST(ClientPagingTest, WatchTreeAssemblesAChunkedSnapshot) {
  auto server = StartServer();
  auto client = ClientFor(server->port());
  const int64_t revision = PutTree(*client, 25, 99);
  absl::Mutex mu;
  std::vector<TreeEvent> events;
  auto watch = client->WatchTree({}, [&](const TreeEvent& e) {
    absl::MutexLock lock(&mu);
    events.push_back(e);
    return true;
  });
  auto count_is = [&](size_t n) {
    absl::MutexLock lock(&mu);
    auto enough = [&]() ABSL_SHARED_LOCKS_REQUIRED(mu) { return events.size() >= n; };
    return mu.AwaitWithTimeout(absl::Condition(&enough), absl::Seconds(20));
  };
  ASSERT_TRUE(count_is(1));
  ASSERT_TRUE(client->PutStatic("late", "world", RigidTransform::Identity()).ok());
  ASSERT_TRUE(count_is(2));
  watch->Cancel();
  absl::MutexLock lock(&mu);
  ASSERT_GE(events.size(), 2u);
  EXPECT_TRUE(events[0].snapshot);
  EXPECT_EQ(events[0].revision, revision);
  EXPECT_EQ(events[0].changes.size(), 2'501u);
  EXPECT_FALSE(events[1].snapshot);
  EXPECT_EQ(events[1].revision, revision + 1);
  ASSERT_EQ(events[1].changes.size(), 1u);
  EXPECT_EQ(events[1].changes[0].frame.name, "late");
}

// A WatchTree server that sends, per call, the events the test scripted for it; a call past
// the script, or one scripted to hold, waits until the client cancels. `parts`: it says in its
// initial metadata that it sends snapshots in parts, as this release's server does.
class ScriptedWatchService final : public v1::FrameTree::Service {
 public:
  struct Call {
    std::vector<v1::WatchTreeEvent> events;
    grpc::Status end;   // after the events
    bool hold = false;  // after the events, wait until the client cancels
  };
  explicit ScriptedWatchService(std::vector<Call> calls, bool parts = true)
      : calls_(std::move(calls)), parts_(parts) {}

  grpc::Status WatchTree(grpc::ServerContext* context, const v1::WatchTreeRequest* request,
                         grpc::ServerWriter<v1::WatchTreeEvent>* writer) override {
    size_t index;
    {
      absl::MutexLock lock(&mu_);
      index = requests_.size();
      requests_.push_back(*request);
    }
    if (parts_) context->AddInitialMetadata(wire::kSnapshotPartsMetadata, "1");
    if (index >= calls_.size()) {
      writer->SendInitialMetadata();
      while (!context->IsCancelled()) absl::SleepFor(absl::Milliseconds(5));
      return grpc::Status::CANCELLED;
    }
    for (const v1::WatchTreeEvent& event : calls_[index].events) writer->Write(event);
    if (calls_[index].hold) {
      while (!context->IsCancelled()) absl::SleepFor(absl::Milliseconds(5));
      return grpc::Status::CANCELLED;
    }
    return calls_[index].end;
  }
  std::vector<v1::WatchTreeRequest> requests() {
    absl::MutexLock lock(&mu_);
    return requests_;
  }

 private:
  const std::vector<Call> calls_;
  const bool parts_;
  absl::Mutex mu_;
  std::vector<v1::WatchTreeRequest> requests_ ABSL_GUARDED_BY(mu_);
};

v1::WatchTreeEvent SnapshotPart(int64_t revision, std::vector<std::string> names, bool complete) {
  v1::WatchTreeEvent event;
  event.set_revision(revision);
  event.set_snapshot(true);
  event.set_snapshot_complete(complete);
  for (const std::string& name : names) {
    v1::FrameChange* change = event.add_changes();
    change->set_kind(v1::FrameChange::KIND_CREATED);
    change->mutable_frame()->set_name(name);
  }
  return event;
}

v1::WatchTreeEvent Change(int64_t revision, const std::string& name) {
  v1::WatchTreeEvent event = SnapshotPart(revision, {name}, false);
  event.set_snapshot(false);
  event.mutable_changes(0)->set_kind(v1::FrameChange::KIND_UPDATED);
  return event;
}

// Runs a watch against `service`; returns the events the callback saw once it saw `n` and the
// service had `calls` calls.
std::vector<TreeEvent> WatchScripted(ScriptedWatchService& service, size_t n, size_t calls) {
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  EXPECT_NE(port, 0);
  ClientOptions options;
  auto client = Client::Connect(absl::StrCat("127.0.0.1:", port), options);
  EXPECT_TRUE(client.ok());
  absl::Mutex mu;
  std::vector<TreeEvent> events;
  WatchTreeOptions watch_options;
  watch_options.watch.reconnect =
      RetryPolicy::Backoff(0, absl::Milliseconds(1), absl::Milliseconds(10));
  auto watch = (*client)->WatchTree(watch_options, [&](const TreeEvent& e) {
    absl::MutexLock lock(&mu);
    events.push_back(e);
    return true;
  });
  {
    absl::MutexLock lock(&mu);
    auto enough = [&]() ABSL_SHARED_LOCKS_REQUIRED(mu) { return events.size() >= n; };
    EXPECT_TRUE(mu.AwaitWithTimeout(absl::Condition(&enough), absl::Seconds(20)));
  }
  const absl::Time deadline = absl::Now() + absl::Seconds(20);
  while (service.requests().size() < calls && absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(5));
  }
  watch->Cancel();
  EXPECT_EQ(watch->Wait().code(), absl::StatusCode::kCancelled);
  server->Shutdown();
  absl::MutexLock lock(&mu);
  return events;
}

// The first stream breaks after one part of its snapshot: nothing of it is delivered; the
// second stream's snapshot (asked again from 0) is, whole, then its change.
TEST(ClientPagingTest, WatchTreeRestartsASnapshotBrokenMidway) {
  ScriptedWatchService service({
      {{SnapshotPart(5, {"world", "stale"}, false)},
       grpc::Status(grpc::StatusCode::UNAVAILABLE, "cut")},
      {{SnapshotPart(7, {"world", "a"}, false), SnapshotPart(7, {"b"}, false),
        SnapshotPart(7, {"c"}, true), Change(8, "a")},
       grpc::Status(grpc::StatusCode::UNAVAILABLE, "cut")},
  });
  const std::vector<TreeEvent> events = WatchScripted(service, 2, 3);
  ASSERT_EQ(events.size(), 2u);
  EXPECT_TRUE(events[0].snapshot);
  EXPECT_EQ(events[0].revision, 7);
  std::vector<std::string> names;
  for (const TreeChange& change : events[0].changes) names.push_back(change.frame.name);
  EXPECT_EQ(names, (std::vector<std::string>{"world", "a", "b", "c"}));
  EXPECT_FALSE(events[1].snapshot);
  EXPECT_EQ(events[1].revision, 8);
  const std::vector<v1::WatchTreeRequest> requests = service.requests();
  ASSERT_GE(requests.size(), 3u);  // the third waits until the client cancels
  EXPECT_EQ(requests[0].start_after_revision(), 0);
  EXPECT_EQ(requests[1].start_after_revision(), 0);  // the broken snapshot is asked again
  EXPECT_EQ(requests[2].start_after_revision(), 8);  // then resumed after what was delivered
}

// A server of the release before parts (no metadata, a snapshot as one event without
// snapshot_complete): the snapshot is delivered as it comes, though nothing follows it (an
// idle tree), and the changes after it as before.
TEST(ClientPagingTest, WatchTreeTakesTheWholeSnapshotOfAnOlderServer) {
  {
    ScriptedWatchService idle({{{SnapshotPart(3, {"world", "a"}, false)},
                                grpc::Status::OK,
                                /*hold=*/true}},
                              /*parts=*/false);
    const std::vector<TreeEvent> events = WatchScripted(idle, 1, 1);
    ASSERT_EQ(events.size(), 1u);
    EXPECT_TRUE(events[0].snapshot);
    EXPECT_EQ(events[0].revision, 3);
    EXPECT_EQ(events[0].changes.size(), 2u);
  }
  ScriptedWatchService busy({{{SnapshotPart(3, {"world", "a"}, false), Change(4, "a")},
                              grpc::Status(grpc::StatusCode::UNAVAILABLE, "cut")}},
                            /*parts=*/false);
  const std::vector<TreeEvent> events = WatchScripted(busy, 2, 1);
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[0].revision, 3);
  EXPECT_EQ(events[0].changes.size(), 2u);
  EXPECT_EQ(events[1].revision, 4);
}

// This release's server, sending parts: a part without snapshot_complete is held back, however
// long the stream is quiet after it.
TEST(ClientPagingTest, WatchTreeHoldsAnUnfinishedSnapshotOfAServerThatSendsParts) {
  ScriptedWatchService service({{{SnapshotPart(3, {"world"}, false)},
                                 grpc::Status::OK,
                                 /*hold=*/true}});
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  auto client = Client::Connect(absl::StrCat("127.0.0.1:", port), ClientOptions());
  ASSERT_TRUE(client.ok());
  std::atomic<int> delivered{0};
  auto watch = (*client)->WatchTree(WatchTreeOptions(), [&](const TreeEvent&) {
    ++delivered;
    return true;
  });
  const absl::Time deadline = absl::Now() + absl::Seconds(20);
  while (service.requests().empty() && absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(5));
  }
  absl::SleepFor(absl::Milliseconds(300));  // the part has long arrived
  EXPECT_EQ(delivered.load(), 0);
  watch->Cancel();
  EXPECT_EQ(watch->Wait().code(), absl::StatusCode::kCancelled);
  server->Shutdown();
}

}  // namespace
}  // namespace frametree
