// frametree::Client against a real in-process server over TCP: typed calls, error details,
// retries (a server that starts late; writes never retried), deadlines (a lookup and a watch),
// and watch resumption (the stream cut while the server runs, and a server restarted and re-fed
// the same batches: the tree is in memory, so a restart starts the revisions over).
#include "client/client.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <thread>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "gtest/gtest.h"
#include "server/auth.h"
#include "server/server.h"
#include "tests/testing/free_port.h"
#include "tests/testing/tcp_proxy.h"

namespace frametree {
namespace {

using testing::TcpProxy;

// Round-off of a few dual-quaternion products of unit-scale poses is ~1e-15; 1e-9 leaves room
// while still catching any wrong convention (errors of order 1).
constexpr double kTol = 1e-9;

#define ASSERT_OK(expr)             \
  do {                              \
    const absl::Status s_ = (expr); \
    ASSERT_TRUE(s_.ok()) << s_;     \
  } while (false)

template <typename T>
const absl::Status& StatusOf(const absl::StatusOr<T>& v) {
  return v.status();
}

std::unique_ptr<server::Server> StartServer(int port = 0) {
  server::ServerOptions options;
  options.listen_address = absl::StrCat("127.0.0.1:", port);
  options.service.ttl_sweep_interval = absl::ZeroDuration();
  auto server = server::Server::Start(options);
  EXPECT_TRUE(server.ok()) << server.status();
  return server.ok() ? *std::move(server) : nullptr;
}

ClientOptions WithRetry(const RetryPolicy& retry) {
  ClientOptions options;
  options.retry = retry;
  return options;
}

std::unique_ptr<Client> ClientFor(int port, ClientOptions options = {}) {
  auto client = Client::Connect(absl::StrCat("127.0.0.1:", port), options);
  EXPECT_TRUE(client.ok());
  return *std::move(client);
}

RigidTransform Pose(double yaw, double x, double y, double z) {
  return RigidTransform::FromRotationTranslation(Quaternion::FromAxisAngle(Vector3::UnitZ(), yaw),
                                                 Vector3(x, y, z));
}

// Collects watch events from the watch thread; the test waits for a condition on them.
template <typename Event>
class Collector {
 public:
  bool Add(const Event& e) {
    absl::MutexLock lock(&mu_);
    events_.push_back(e);
    return true;
  }
  // Waits until `n` events arrived (false after `timeout`).
  bool WaitForCount(size_t n, absl::Duration timeout = absl::Seconds(20)) {
    absl::MutexLock lock(&mu_);
    auto enough = [this, n]() ABSL_SHARED_LOCKS_REQUIRED(mu_) { return events_.size() >= n; };
    return mu_.AwaitWithTimeout(absl::Condition(&enough), timeout);
  }
  std::vector<Event> events() {
    absl::MutexLock lock(&mu_);
    return events_;
  }

 private:
  absl::Mutex mu_;
  std::vector<Event> events_ ABSL_GUARDED_BY(mu_);
};

std::vector<int64_t> Revisions(const std::vector<TreeEvent>& events) {
  std::vector<int64_t> out;
  for (const TreeEvent& e : events) out.push_back(e.revision);
  return out;
}

// Waits until `condition` holds, polling every 10 ms; false after `timeout`.
template <typename Condition>
bool WaitUntil(Condition condition, absl::Duration timeout = absl::Seconds(20)) {
  const absl::Time deadline = absl::Now() + timeout;
  while (!condition()) {
    if (absl::Now() > deadline) return false;
    absl::SleepFor(absl::Milliseconds(10));
  }
  return true;
}

// The calls of `method` the server has finished (a stream counts when it ends).
int64_t FinishedCalls(const ServerStats& stats, absl::string_view method) {
  for (const MethodStats& m : stats.methods) {
    if (m.method == method) return m.calls;
  }
  return 0;
}

// The same batches for every server of a test: frame f<i> under world, one per revision.
void Feed(Client& client, int from, int to) {
  for (int i = from; i <= to; ++i) {
    const auto result = i == 1 ? client.PutStatic("world", "", RigidTransform::Identity())
                               : client.PutStatic(absl::StrCat("f", i), "world", Pose(0, i, 0, 0));
    ASSERT_TRUE(result.ok()) << result.status();
    ASSERT_EQ(result->revision, i);
  }
}

// ------------------------------------------------------------------------- typed calls

TEST(ClientTest, TypedCallsReturnCoreTypes) {
  auto server = StartServer();
  auto client = ClientFor(server->port());
  const RigidTransform X_world_base = Pose(std::numbers::pi / 2, 1, 0, 0);
  const RigidTransform X_base_cam = Pose(0.3, 0, 0.2, 0.5);
  ASSERT_OK(StatusOf(client->PutStatic("world", "", RigidTransform::Identity())));
  ASSERT_OK(StatusOf(client->PutStatic("base", "world", X_world_base)));
  auto put = client->PutStatic("cam", "base", X_base_cam);
  ASSERT_OK(StatusOf(put));
  EXPECT_EQ(put->revision, 3);

  auto X_world_cam = client->Lookup("world", "cam");
  ASSERT_OK(StatusOf(X_world_cam));
  EXPECT_TRUE(X_world_cam->X_TS.IsApprox(X_world_base * X_base_cam, kTol, kTol));
  EXPECT_EQ(X_world_cam->revision, 3);

  auto list = client->ListFrames();
  ASSERT_OK(StatusOf(list));
  ASSERT_EQ(list->frames.size(), 3u);
  EXPECT_EQ(list->frames[0].name, "world");  // parents first
  EXPECT_EQ(list->frames[2].name, "cam");
  EXPECT_TRUE(list->frames[2].X_PC.IsApprox(X_base_cam, kTol, kTol));

  auto frame = client->GetFrame("base");
  ASSERT_OK(StatusOf(frame));
  EXPECT_EQ(frame->frame.parent, "world");
  EXPECT_EQ(frame->frame.child_count, 1);

  // X_cam_world * X_world_base = X_cam_base.
  auto composed = client->Compose(
      {ComposeTerm{LookupQuery::Of("cam", "world"), false}, ComposeTerm{X_world_base, false}});
  ASSERT_OK(StatusOf(composed));
  EXPECT_TRUE(composed->X.IsApprox(X_base_cam.Inverse(), kTol, kTol));

  const Vector3 p_cam(1, 2, 3);
  auto applied = client->Apply(ComposeTerm{LookupQuery::Of("world", "cam"), false}, {p_cam},
                               {Vector3::UnitX()});
  ASSERT_OK(StatusOf(applied));
  ASSERT_EQ(applied->points_A.size(), 1u);
  const Vector3 expected = X_world_base * (X_base_cam * p_cam);
  EXPECT_NEAR((applied->points_A[0] - expected).Norm(), 0, kTol);
  EXPECT_NEAR(
      (applied->vectors_A[0] - (X_world_base * X_base_cam).RotateVector(Vector3::UnitX())).Norm(),
      0, kTol);

  auto batch =
      client->LookupBatch({LookupQuery::Of("world", "base"), LookupQuery::Of("world", "nosuch")});
  ASSERT_OK(StatusOf(batch));
  ASSERT_EQ(batch->results.size(), 2u);
  EXPECT_TRUE(batch->results[0].ok());
  EXPECT_EQ(batch->results[1].status().code(), absl::StatusCode::kNotFound);
  ASSERT_TRUE(GetErrorDetail(batch->results[1].status()).has_value());
  EXPECT_EQ(GetErrorDetail(batch->results[1].status())->frame(), "nosuch");

  auto stats = client->GetStats();
  ASSERT_OK(StatusOf(stats));
  EXPECT_EQ(stats->frames, 3);
  EXPECT_EQ(stats->revision, 3);

  auto deleted = client->DeleteFrames({"base"}, /*recursive=*/true);
  ASSERT_OK(StatusOf(deleted));
  EXPECT_EQ(deleted->deleted.size(), 2u);
  auto health = client->Health();
  ASSERT_OK(StatusOf(health));
  EXPECT_EQ(*health, "SERVING");
}

TEST(ClientTest, ErrorsKeepCodeMessageAndDetail) {
  auto server = StartServer();
  auto client = ClientFor(server->port());
  ASSERT_OK(StatusOf(client->PutStatic("world", "", RigidTransform::Identity())));
  auto missing = client->Lookup("world", "ghost");
  ASSERT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("ghost"), absl::string_view::npos) << missing.status();
  std::optional<v1::ErrorDetail> detail = GetErrorDetail(missing.status());
  ASSERT_TRUE(detail.has_value());
  EXPECT_EQ(detail->frame(), "ghost");
  EXPECT_EQ(detail->revision(), 1);

  // Compare-and-set failure: ABORTED with the actual revision in the detail.
  auto cas = client->DeleteFrames({"world"}, false, /*expected_revision=*/7);
  ASSERT_EQ(cas.status().code(), absl::StatusCode::kAborted) << cas.status();
  ASSERT_TRUE(GetErrorDetail(cas.status()).has_value());
  EXPECT_EQ(GetErrorDetail(cas.status())->revision(), 1);

  // A connection failure has no server detail.
  auto nothing = ClientFor(testing::FreeLoopbackPort(), WithRetry(RetryPolicy::None()))->GetStats();
  EXPECT_EQ(nothing.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_FALSE(GetErrorDetail(nothing.status()).has_value());
}

// ------------------------------------------------------------------------- retries

// The client talks to a proxy whose backend does not exist yet: each connection attempt is
// accepted and closed (UNAVAILABLE). The server is started only once the client has tried
// twice, so the read succeeds only by retrying.
TEST(ClientRetryTest, ReadsWaitForAServerThatStartsLate) {
  TcpProxy proxy(testing::FreeLoopbackPort());
  ClientOptions options;
  options.retry = RetryPolicy::Backoff(50, absl::Milliseconds(50), absl::Milliseconds(200));
  options.channel.initial_reconnect_backoff = absl::Milliseconds(50);
  options.channel.max_reconnect_backoff = absl::Milliseconds(200);
  auto client = ClientFor(proxy.port(), options);
  std::unique_ptr<server::Server> server;
  std::thread starter([&] {
    if (!WaitUntil([&] { return proxy.accepted() >= 2; })) return;
    server = StartServer();
    proxy.SetBackend(server->port());
  });
  auto stats = client->GetStats(CallOptions::Timeout(absl::Seconds(20)));
  starter.join();
  ASSERT_OK(StatusOf(stats));
  EXPECT_GE(proxy.accepted(), 3);  // two refused attempts, then the one that got through
  EXPECT_EQ(stats->revision, 0);
}

TEST(ClientRetryTest, NoRetryWhenDisabled) {
  auto client = ClientFor(testing::FreeLoopbackPort(), WithRetry(RetryPolicy::None()));
  const absl::Time start = absl::Now();
  auto result =
      client->Lookup("a", "b", LookupTime::Latest(), CallOptions::Timeout(absl::Seconds(10)));
  EXPECT_EQ(result.status().code(), absl::StatusCode::kUnavailable) << result.status();
  EXPECT_LT(absl::Now() - start, absl::Seconds(5));  // failed fast, no wait for the deadline
}

// As above, but the server starts as soon as the write returns or a second connection is
// tried: a write that were retried would go through to it.
TEST(ClientRetryTest, WritesAreNeverRetried) {
  TcpProxy proxy(testing::FreeLoopbackPort());
  ClientOptions options;
  options.retry = RetryPolicy::Backoff(50, absl::Milliseconds(50), absl::Milliseconds(200));
  options.channel.initial_reconnect_backoff = absl::Milliseconds(50);
  options.channel.max_reconnect_backoff = absl::Milliseconds(200);
  auto client = ClientFor(proxy.port(), options);
  std::unique_ptr<server::Server> server;
  std::atomic<bool> returned{false};
  std::thread starter([&] {
    WaitUntil([&] { return returned.load() || proxy.accepted() >= 2; });
    server = StartServer();
    proxy.SetBackend(server->port());
  });
  auto put = client->PutStatic("world", "", RigidTransform::Identity(),
                               CallOptions::Timeout(absl::Seconds(20)));
  returned = true;
  EXPECT_EQ(put.status().code(), absl::StatusCode::kUnavailable) << put.status();
  starter.join();
  // The read retries until the server is there, and shows the write was never applied.
  auto list = client->ListFrames("", 0, CallOptions::Timeout(absl::Seconds(20)));
  ASSERT_OK(StatusOf(list));
  EXPECT_TRUE(list->frames.empty());
  EXPECT_EQ(list->revision, 0);
}

// ------------------------------------------------------------------------- deadlines

TEST(ClientDeadlineTest, PerCallDeadlineBoundsTheRetries) {
  ClientOptions options;
  options.retry = RetryPolicy::Backoff(1000, absl::Milliseconds(20), absl::Milliseconds(50));
  auto client = ClientFor(testing::FreeLoopbackPort(), options);
  const absl::Duration timeout = absl::Milliseconds(400);
  const absl::Time start = absl::Now();
  auto result = client->Lookup("a", "b", LookupTime::Latest(), CallOptions::Timeout(timeout));
  const absl::Duration took = absl::Now() - start;
  EXPECT_TRUE(result.status().code() == absl::StatusCode::kUnavailable ||
              result.status().code() == absl::StatusCode::kDeadlineExceeded)
      << result.status();
  // It retried up to the deadline (a lower bound: it stops when the next backoff would pass it;
  // a loaded machine only makes it later) and not for the 1000 attempts of its policy (about
  // 50 s): the upper bound leaves 5 s of slack.
  EXPECT_GE(took, timeout - absl::Milliseconds(100));
  EXPECT_LT(took, timeout + absl::Seconds(5));
}

TEST(ClientDeadlineTest, DefaultTimeoutApplies) {
  ClientOptions options;
  options.default_timeout = absl::Milliseconds(300);
  options.retry = RetryPolicy::Backoff(1000, absl::Milliseconds(20), absl::Milliseconds(50));
  auto client = ClientFor(testing::FreeLoopbackPort(), options);
  const absl::Time start = absl::Now();
  EXPECT_FALSE(client->ListFrames().ok());
  // Not the 1000 attempts of its policy (about 50 s): 5 s of slack.
  EXPECT_LT(absl::Now() - start, absl::Milliseconds(300) + absl::Seconds(5));
}

TEST(ClientDeadlineTest, WatchEndsAtItsDeadline) {
  auto server = StartServer();
  auto client = ClientFor(server->port());
  Collector<TreeEvent> events;
  WatchTreeOptions options;
  options.watch.call.timeout = absl::Milliseconds(500);
  const absl::Time start = absl::Now();
  auto watch = client->WatchTree(options, [&](const TreeEvent& e) { return events.Add(e); });
  const absl::Status status = watch->Wait();
  const absl::Duration took = absl::Now() - start;
  EXPECT_EQ(status.code(), absl::StatusCode::kDeadlineExceeded) << status;
  EXPECT_GE(took, absl::Milliseconds(450));  // gRPC deadlines never fire early
  EXPECT_LT(took, absl::Seconds(10));        // and the watch does not outlive its own
  ASSERT_EQ(events.events().size(), 1u);     // the snapshot of the empty tree
  EXPECT_TRUE(events.events()[0].snapshot);
}

// ClientOptions::token goes with every call, unary and streaming, as a bearer token.
TEST(ClientAuthTest, TokenIsSentWithEveryCall) {
  const std::string auth_file =
      absl::StrCat(::testing::TempDir(), "/frametree-client-auth-", getpid(), ".txt");
  {
    std::ofstream out(auth_file);
    out << "sha256:" << server::Sha256Hex("client-test-token") << " tester write\n";
  }
  server::ServerOptions options;
  options.listen_address = "127.0.0.1:0";
  options.auth.file = auth_file;
  auto server = server::Server::Start(options);
  ASSERT_TRUE(server.ok()) << server.status();
  ClientOptions with_token;
  with_token.token = "client-test-token";
  auto client = ClientFor((*server)->port(), with_token);
  auto anonymous = ClientFor((*server)->port());
  const auto denied = anonymous->PutStatic("world", "", RigidTransform::Identity());
  EXPECT_EQ(denied.status().code(), absl::StatusCode::kUnauthenticated) << denied.status();
  Feed(*client, 1, 2);
  const auto frames = client->ListFrames();
  ASSERT_TRUE(frames.ok()) << frames.status();
  ASSERT_EQ(frames->frames.size(), 2u);
  EXPECT_EQ(frames->frames[1].authority, "tester");  // the credential's name
  Collector<TreeEvent> events;
  auto watch = client->WatchTree({}, [&](const TreeEvent& e) { return events.Add(e); });
  ASSERT_TRUE(events.WaitForCount(1));
  EXPECT_TRUE(events.events()[0].snapshot);
  watch->Cancel();
  EXPECT_EQ(watch->Wait().code(), absl::StatusCode::kCancelled);
  Collector<TreeEvent> refused;
  auto no_token = anonymous->WatchTree({}, [&](const TreeEvent& e) { return refused.Add(e); });
  EXPECT_EQ(no_token->Wait().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_TRUE(refused.events().empty());
  std::remove(auth_file.c_str());
}

TEST(ClientWatchTest, CancelEndsTheWatch) {
  auto server = StartServer();
  auto client = ClientFor(server->port());
  Collector<TreeEvent> events;
  auto watch = client->WatchTree({}, [&](const TreeEvent& e) { return events.Add(e); });
  ASSERT_TRUE(events.WaitForCount(1));
  watch->Cancel();
  EXPECT_EQ(watch->Wait().code(), absl::StatusCode::kCancelled);
}

TEST(ClientWatchTest, CallbackReturningFalseStops) {
  auto server = StartServer();
  auto client = ClientFor(server->port());
  Feed(*client, 1, 3);
  int calls = 0;
  WatchTreeOptions options;
  options.start_after_revision = 1;
  auto watch = client->WatchTree(options, [&](const TreeEvent&) { return ++calls < 2; });
  EXPECT_TRUE(watch->Wait().ok());
  EXPECT_EQ(calls, 2);
  EXPECT_EQ(watch->last_revision(), 3);
}

// ------------------------------------------------------------------------- resumption

WatchOptions FastReconnect(std::atomic<int>* disconnects) {
  WatchOptions w;
  w.reconnect = RetryPolicy::Backoff(0, absl::Milliseconds(50), absl::Milliseconds(200));
  w.on_disconnect = [disconnects](const absl::Status&) { ++*disconnects; };
  return w;
}

ClientOptions FastChannel() {
  ClientOptions options;
  options.channel.initial_reconnect_backoff = absl::Milliseconds(50);
  options.channel.max_reconnect_backoff = absl::Milliseconds(200);
  return options;
}

// The stream is cut (the network fails) while the server goes on committing: the watch resumes
// after the last revision it delivered and misses nothing of what was committed meanwhile.
TEST(ClientWatchResumeTest, ResumesAfterTheStreamIsCut) {
  auto server = StartServer();
  TcpProxy proxy(server->port());
  auto direct = ClientFor(server->port());
  auto client = ClientFor(proxy.port(), FastChannel());
  std::atomic<int> disconnects{0};
  Collector<TreeEvent> events;
  WatchTreeOptions options;
  options.watch = FastReconnect(&disconnects);
  auto watch = client->WatchTree(options, [&](const TreeEvent& e) { return events.Add(e); });
  ASSERT_TRUE(events.WaitForCount(1));  // the snapshot at revision 0
  Feed(*direct, 1, 3);
  ASSERT_TRUE(events.WaitForCount(4));
  proxy.DropAll();
  Feed(*direct, 4, 6);  // committed while the watch may be disconnected
  ASSERT_TRUE(events.WaitForCount(7)) << events.events().size();
  Feed(*direct, 7, 7);
  ASSERT_TRUE(events.WaitForCount(8));
  watch->Cancel();
  EXPECT_EQ(watch->Wait().code(), absl::StatusCode::kCancelled);
  const std::vector<TreeEvent> got = events.events();
  EXPECT_EQ(Revisions(got), (std::vector<int64_t>{0, 1, 2, 3, 4, 5, 6, 7}));
  EXPECT_TRUE(got[0].snapshot);
  for (size_t i = 1; i < got.size(); ++i) EXPECT_FALSE(got[i].snapshot) << i;
  ASSERT_EQ(got[5].changes.size(), 1u);
  EXPECT_EQ(got[5].changes[0].frame.name, "f5");
  EXPECT_GE(disconnects.load(), 1);
  EXPECT_GE(proxy.accepted(), 2);  // it really reconnected
}

// The server stops (its watches end with UNAVAILABLE) and a new one takes over with the same
// history: here a fresh in-memory server re-fed the same batches, so revision n is the same
// change on both. The watch resumes after its last revision: no gap, no duplicate.
TEST(ClientWatchResumeTest, ResumesAcrossAServerRestartWithTheSameHistory) {
  auto first = StartServer();
  TcpProxy proxy(first->port());
  auto client = ClientFor(proxy.port(), FastChannel());
  std::atomic<int> disconnects{0};
  Collector<TreeEvent> events;
  WatchTreeOptions options;
  options.watch = FastReconnect(&disconnects);
  auto watch = client->WatchTree(options, [&](const TreeEvent& e) { return events.Add(e); });
  ASSERT_TRUE(events.WaitForCount(1));
  Feed(*ClientFor(first->port()), 1, 3);
  ASSERT_TRUE(events.WaitForCount(4));

  first->Shutdown(absl::Milliseconds(100));
  first.reset();
  // Until the proxy points at the new server, reconnections fail (UNAVAILABLE) and back off.
  const int accepted = proxy.accepted();
  auto second = StartServer();
  Feed(*ClientFor(second->port()), 1, 5);  // the same history, then two more revisions
  // Let two reconnections fail against the stopped server first.
  ASSERT_TRUE(WaitUntil([&] { return proxy.accepted() >= accepted + 2; }));
  proxy.SetBackend(second->port());
  ASSERT_TRUE(events.WaitForCount(6)) << events.events().size();
  Feed(*ClientFor(second->port()), 6, 6);
  ASSERT_TRUE(events.WaitForCount(7));
  watch->Cancel();
  watch->Wait().IgnoreError();
  const std::vector<TreeEvent> got = events.events();
  EXPECT_EQ(Revisions(got), (std::vector<int64_t>{0, 1, 2, 3, 4, 5, 6}));
  ASSERT_EQ(got[4].changes.size(), 1u);
  EXPECT_EQ(got[4].changes[0].frame.name, "f4");
  EXPECT_EQ(got[4].changes[0].kind, TreeChangeKind::kCreated);
  EXPECT_GE(disconnects.load(), 2);  // the shutdown, then failed reconnections
}

// A server that lost its history (restarted empty) cannot resume: by default the watch ends
// with OUT_OF_RANGE rather than silently skipping or replaying revisions.
TEST(ClientWatchResumeTest, LostHistoryEndsTheWatchOrResyncs) {
  for (const bool resync : {false, true}) {
    SCOPED_TRACE(resync ? "resync" : "fail");
    auto first = StartServer();
    TcpProxy proxy(first->port());
    auto client = ClientFor(proxy.port(), FastChannel());
    std::atomic<int> disconnects{0};
    Collector<TreeEvent> events;
    WatchTreeOptions options;
    options.watch = FastReconnect(&disconnects);
    options.watch.resync_with_snapshot = resync;
    auto watch = client->WatchTree(options, [&](const TreeEvent& e) { return events.Add(e); });
    ASSERT_TRUE(events.WaitForCount(1));  // the snapshot, before the writes
    Feed(*ClientFor(first->port()), 1, 3);
    ASSERT_TRUE(events.WaitForCount(4));
    first->Shutdown(absl::Milliseconds(100));
    first.reset();
    auto second = StartServer();
    Feed(*ClientFor(second->port()), 1, 1);  // a different, shorter history
    proxy.SetBackend(second->port());
    if (!resync) {
      const absl::Status status = watch->Wait();
      EXPECT_EQ(status.code(), absl::StatusCode::kOutOfRange) << status;
      EXPECT_EQ(events.events().size(), 4u);
    } else {
      ASSERT_TRUE(events.WaitForCount(5));
      const TreeEvent resynced = events.events()[4];
      EXPECT_TRUE(resynced.snapshot);
      EXPECT_EQ(resynced.revision, 1);
      ASSERT_EQ(resynced.changes.size(), 1u);
      EXPECT_EQ(resynced.changes[0].frame.name, "world");
      watch->Cancel();
      watch->Wait().IgnoreError();
    }
  }
}

// WatchTransform has no resume point on the wire: after a reconnect the server sends the
// current value, which the client drops when its revision was already delivered.
TEST(ClientWatchResumeTest, TransformWatchDeliversEachRevisionOnce) {
  auto server = StartServer();
  TcpProxy proxy(server->port());
  auto direct = ClientFor(server->port());
  ASSERT_OK(StatusOf(direct->PutStatic("world", "", RigidTransform::Identity())));
  ASSERT_OK(StatusOf(direct->PutSample("arm", "world", Pose(0, 1, 0, 0))));
  auto client = ClientFor(proxy.port(), FastChannel());
  std::atomic<int> disconnects{0};
  Collector<TransformEvent> events;
  WatchTransformOptions options;
  options.watch = FastReconnect(&disconnects);
  auto watch = client->WatchTransform("world", "arm", options,
                                      [&](const TransformEvent& e) { return events.Add(e); });
  ASSERT_TRUE(events.WaitForCount(1));
  proxy.DropAll();
  // Wait until the server ended the cut stream and holds the new one: that one's first event
  // is the current value at revision 2 again, ahead of any later revision on it.
  ASSERT_TRUE(WaitUntil([&] {
    const auto stats = direct->GetStats();
    return stats.ok() && FinishedCalls(*stats, "WatchTransform") >= 1 && stats->watchers == 1;
  })) << "disconnects: "
      << disconnects.load() << ", accepted: " << proxy.accepted();
  ASSERT_GE(disconnects.load(), 1);
  ASSERT_OK(StatusOf(direct->PutSample("arm", "world", Pose(0, 2, 0, 0))));
  // A duplicate of revision 2 would come before revision 3. Revision 4 is committed only once 3
  // arrived: a stream whose write is still in flight sends the newest value next (coalescing).
  ASSERT_TRUE(events.WaitForCount(2)) << events.events().size();
  ASSERT_OK(StatusOf(direct->PutSample("arm", "world", Pose(0, 3, 0, 0))));
  ASSERT_TRUE(events.WaitForCount(3)) << events.events().size();
  watch->Cancel();
  watch->Wait().IgnoreError();
  const std::vector<TransformEvent> got = events.events();
  ASSERT_EQ(got.size(), 3u);
  EXPECT_EQ(got[0].revision, 2);
  EXPECT_EQ(got[1].revision, 3);
  EXPECT_EQ(got[2].revision, 4);
  ASSERT_TRUE(got[1].value.ok()) << got[1].value.status();
  EXPECT_NEAR(got[1].value->X_TS.translation().x, 2, kTol);
}

}  // namespace
}  // namespace frametree
