// How a Mirror follows the server through what happens to it: a subtree (frames entering and
// leaving it), a credential limited to prefixes, the staleness bound, a stream that fell
// behind the retained window (resync), a memory store restarted (another incarnation: resync)
// and a file store restarted (the same incarnation: resume), all through a TCP proxy that cuts,
// freezes or redirects the connection.
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "client/mirror.h"
#include "gtest/gtest.h"
#include "server/auth.h"
#include "tests/client/mirror_test_util.h"
#include "tests/testing/tcp_proxy.h"
#include "wire/error_detail.h"

namespace frametree {
namespace {

using testing::ConnectTo;
using testing::ExpectSameLookup;
using testing::ExpectSameTree;
using testing::StartMirrorServer;
using testing::TcpProxy;
using testing::Yaw;

MirrorOptions Quick() {
  MirrorOptions options;
  options.initial_backoff = absl::Milliseconds(10);
  options.max_backoff = absl::Milliseconds(50);
  options.keepalive = absl::Milliseconds(50);
  return options;
}

void ExpectMirrorEqualsServer(server::Server& server, const Mirror& mirror,
                              const std::string& root = "",
                              const std::vector<std::string>& brought = {}) {
  const int64_t revision = server.service().tree().revision();
  ASSERT_TRUE(mirror.WaitForRevision(revision, absl::Now() + absl::Seconds(10)).ok())
      << mirror.status().last_error;
  absl::StatusOr<std::shared_ptr<const Snapshot>> got = mirror.snapshot(revision);
  ASSERT_TRUE(got.ok()) << got.status();
  ExpectSameTree(*server.service().tree().snapshot(), **got, revision, root, brought);
}

TEST(MirrorFollowTest, ASubtreeHoldsOnlyItsFramesAsTheyEnterAndLeave) {
  auto server = StartMirrorServer();
  auto client = ConnectTo(server->port());
  for (const auto& [name, parent] :
       std::vector<std::pair<std::string, std::string>>{{"world", ""},
                                                        {"robot", "world"},
                                                        {"arm", "robot"},
                                                        {"tool", "arm"},
                                                        {"other", "world"},
                                                        {"x", "other"}}) {
    ASSERT_OK(client->PutStatic(name, parent, Yaw(0.1, 1, 0, 0)).status());
  }
  MirrorOptions options = Quick();
  options.root = "robot";
  std::unique_ptr<Mirror> mirror = Mirror::Start(*client, options);
  ASSERT_OK(mirror->WaitUntilSynced(absl::Now() + absl::Seconds(10)));
  ASSERT_NO_FATAL_FAILURE(ExpectMirrorEqualsServer(*server, *mirror, "robot"));
  EXPECT_EQ(mirror->status().frames, 3);
  ExpectSameLookup(*client, *mirror, LookupQuery::Of("robot", "tool"), 0);

  // Outside the subtree: named in the error.
  absl::StatusOr<LookupResult> outside = mirror->Lookup("world", "tool");
  EXPECT_EQ(outside.status().code(), absl::StatusCode::kNotFound);
  EXPECT_TRUE(absl::StrContains(outside.status().message(), "subtree of 'robot'"))
      << outside.status();
  EXPECT_EQ(wire::DetailOf(outside.status()).frame(), "world");
  // The root keeps its place in the server's tree.
  absl::StatusOr<FrameAt> root = mirror->GetFrame("robot");
  ASSERT_OK(root.status());
  EXPECT_EQ(root->frame.parent, "world");
  EXPECT_EQ(root->frame.depth, 1);
  absl::StatusOr<FrameAt> tool = mirror->GetFrame("tool");
  ASSERT_OK(tool.status());
  EXPECT_EQ(tool->frame.depth, 3);

  // A write outside changes nothing here, but the mirror still reaches its revision.
  absl::StatusOr<WriteResult> w = client->PutStatic("x", "other", Yaw(0.2, 0, 1, 0));
  ASSERT_OK(w.status());
  ASSERT_OK(mirror->WaitForRevision(w->revision, absl::Now() + absl::Seconds(10)));
  EXPECT_EQ(mirror->Lookup("robot", "arm")->revision, w->revision);

  // "other" moves in with its child, then out again.
  WriteBatch in;
  in.ops.push_back(PutFrame{"other", "arm", FrameKind::kStatic, {}, {}, {}});
  ASSERT_OK(client->PutFrames(in).status());
  ASSERT_NO_FATAL_FAILURE(ExpectMirrorEqualsServer(*server, *mirror, "robot", {"x"}));
  EXPECT_EQ(mirror->status().frames, 5);
  ExpectSameLookup(*client, *mirror, LookupQuery::Of("robot", "x"), 0);
  WriteBatch out;
  out.ops.push_back(PutFrame{"other", "world", FrameKind::kStatic, {}, {}, {}});
  ASSERT_OK(client->PutFrames(out).status());
  ASSERT_NO_FATAL_FAILURE(ExpectMirrorEqualsServer(*server, *mirror, "robot"));
  EXPECT_EQ(mirror->status().frames, 3);
  EXPECT_EQ(mirror->Lookup("robot", "x").status().code(), absl::StatusCode::kNotFound);

  // The root itself goes and comes back.
  ASSERT_OK(client->DeleteFrames({"robot"}, true).status());
  ASSERT_OK(mirror->WaitForRevision(server->service().tree().revision(),
                                    absl::Now() + absl::Seconds(10)));
  EXPECT_EQ(mirror->status().frames, 0);
  ASSERT_OK(client->PutStatic("robot", "world", Yaw(0.3, 0, 0, 1)).status());
  ASSERT_OK(client->PutStatic("arm", "robot", Yaw(0.4, 0, 0, 1)).status());
  ASSERT_NO_FATAL_FAILURE(ExpectMirrorEqualsServer(*server, *mirror, "robot"));
  ExpectSameLookup(*client, *mirror, LookupQuery::Of("robot", "arm"), 0);
  EXPECT_EQ(mirror->status().resyncs, 0);
}

TEST(MirrorFollowTest, ACredentialLimitedToPrefixesGetsOnlyItsFrames) {
  const std::string auth_file =
      absl::StrCat(::testing::TempDir(), "/frametree-mirror-auth-", getpid(), ".txt");
  {
    std::ofstream file(auth_file);
    file << "sha256:" << server::Sha256Hex("writer-token") << " writer write\n";
    file << "sha256:" << server::Sha256Hex("robot1-token") << " robot1 read robot1/\n";
  }
  server::ServerOptions options;
  options.auth.file = auth_file;
  auto server = StartMirrorServer(options);
  ClientOptions writer_options;
  writer_options.token = "writer-token";
  auto writer = ConnectTo(server->port(), writer_options);
  for (const auto& [name, parent] :
       std::vector<std::pair<std::string, std::string>>{{"world", ""},
                                                        {"robot1/base", "world"},
                                                        {"robot1/arm", "robot1/base"},
                                                        {"robot2/base", "world"},
                                                        {"robot2/arm", "robot2/base"}}) {
    ASSERT_OK(writer->PutStatic(name, parent, Yaw(0.5, 1, 2, 3)).status());
  }
  ClientOptions reader_options;
  reader_options.token = "robot1-token";
  auto reader = ConnectTo(server->port(), reader_options);
  std::unique_ptr<Mirror> mirror = Mirror::Start(*reader, Quick());
  ASSERT_OK(mirror->WaitUntilSynced(absl::Now() + absl::Seconds(10)));
  ASSERT_OK(writer->PutStatic("robot2/tool", "robot2/arm", Yaw(0, 0, 0, 1)).status());
  absl::StatusOr<WriteResult> w = writer->PutStatic("robot1/tool", "robot1/arm", Yaw(0, 0, 0, 1));
  ASSERT_OK(w.status());
  ASSERT_OK(mirror->WaitForRevision(w->revision, absl::Now() + absl::Seconds(10)));

  absl::StatusOr<FrameList> frames = mirror->ListFrames();
  ASSERT_OK(frames.status());
  std::vector<std::string> names;
  for (const FrameInfo& f : frames->frames) names.push_back(f.name);
  EXPECT_EQ(names, (std::vector<std::string>{"robot1/base", "robot1/arm", "robot1/tool"}));
  EXPECT_EQ(frames->frames[0].parent, "world");  // as the server lists it to this caller
  EXPECT_EQ(frames->frames[0].depth, 1);
  ExpectSameLookup(*reader, *mirror, LookupQuery::Of("robot1/base", "robot1/tool"), 0);
  EXPECT_EQ(mirror->Lookup("robot2/base", "robot1/tool").status().code(),
            absl::StatusCode::kNotFound);

  // The stream itself carried none of the other frames.
  grpc::ClientContext context;
  context.AddMetadata("authorization", "Bearer robot1-token");
  v1::WatchTreeRequest request;
  request.set_mirror(true);
  auto stream = reader->stub().WatchTree(&context, request);
  v1::WatchTreeEvent event;
  ASSERT_TRUE(stream->Read(&event));
  ASSERT_TRUE(event.snapshot_complete());
  for (const v1::FrameChange& change : event.changes()) {
    EXPECT_TRUE(absl::StartsWith(change.frame().name(), "robot1/")) << change.frame().name();
  }
  ASSERT_OK(writer->PutStatic("robot2/x", "robot2/base", Yaw(0, 0, 0, 1)).status());
  ASSERT_OK(writer->PutStatic("robot1/x", "robot1/base", Yaw(0, 0, 0, 1)).status());
  // Then (after progress events, which carry no frames) robot1/x, and nothing of robot2.
  bool got_x = false;
  for (int i = 0; i < 20 && !got_x; ++i) {
    ASSERT_TRUE(stream->Read(&event));
    EXPECT_TRUE(event.progress() || event.changes_size() > 0);
    for (const v1::FrameChange& change : event.changes()) {
      EXPECT_EQ(change.frame().name(), "robot1/x");
      got_x = true;
    }
  }
  EXPECT_TRUE(got_x);
  context.TryCancel();
  (void)stream->Finish();
  std::remove(auth_file.c_str());
}

TEST(MirrorFollowTest, TheStalenessBoundRefusesAnOldTreeAndKeepalivesKeepAnIdleOneFresh) {
  auto server = StartMirrorServer();
  TcpProxy proxy(server->port());
  auto client = ConnectTo(proxy.port());
  ASSERT_OK(client->PutStatic("world", "", RigidTransform::Identity()).status());
  ASSERT_OK(client->PutStatic("a", "world", Yaw(0, 1, 0, 0)).status());
  MirrorOptions options = Quick();
  options.staleness_bound = absl::Milliseconds(400);
  std::unique_ptr<Mirror> mirror = Mirror::Start(*client, options);
  ASSERT_OK(mirror->WaitUntilSynced(absl::Now() + absl::Seconds(10)));
  // Idle for longer than the bound: the keepalives keep it fresh.
  absl::SleepFor(absl::Seconds(1));
  ASSERT_OK(mirror->Lookup("world", "a").status());
  EXPECT_LT(mirror->status().age, absl::Milliseconds(400));

  // The network stops passing bytes: past the bound, reads refuse.
  proxy.Freeze();
  absl::SleepFor(absl::Milliseconds(700));
  absl::StatusOr<LookupResult> stale = mirror->Lookup("world", "a");
  EXPECT_EQ(stale.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_TRUE(absl::StrContains(stale.status().message(), "stale mirror")) << stale.status();
  EXPECT_TRUE(absl::StrContains(stale.status().message(), "last revision applied is 2"))
      << stale.status();
  EXPECT_EQ(wire::DetailOf(stale.status()).revision(), 2);
  proxy.Thaw();
  const absl::Time deadline = absl::Now() + absl::Seconds(10);
  while (!mirror->Lookup("world", "a").ok() && absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(10));
  }
  ASSERT_OK(mirror->Lookup("world", "a").status());
}

TEST(MirrorFollowTest, AMirrorThatFellBehindTheWindowResyncsAndAnswersMeanwhile) {
  server::ServerOptions options;
  options.tree.retained_revisions = 4;
  auto server = StartMirrorServer(options);
  TcpProxy proxy(server->port());
  auto client = ConnectTo(proxy.port());
  ASSERT_OK(client->PutStatic("world", "", RigidTransform::Identity()).status());
  ASSERT_OK(client->PutStatic("a", "world", Yaw(0, 1, 0, 0)).status());
  std::unique_ptr<Mirror> mirror = Mirror::Start(*client, Quick());
  ASSERT_OK(mirror->WaitUntilSynced(absl::Now() + absl::Seconds(10)));

  // Cut off (every reconnection refused) while the server moves 20 revisions on.
  proxy.SetBackend(1);
  proxy.DropAll();
  auto direct = ConnectTo(server->port());
  for (int i = 0; i < 20; ++i) {
    ASSERT_OK(direct->PutStatic("a", "world", Yaw(0.01 * i, 1 + i, 0, 0)).status());
  }
  // The old copy still answers (no staleness bound).
  absl::StatusOr<LookupResult> old = mirror->Lookup("world", "a");
  ASSERT_OK(old.status());
  EXPECT_EQ(old->revision, 2);
  EXPECT_NE(mirror->status().state, MirrorStatus::State::kLive);

  proxy.SetBackend(server->port());
  ASSERT_NO_FATAL_FAILURE(ExpectMirrorEqualsServer(*server, *mirror));
  MirrorStatus status = mirror->status();
  EXPECT_EQ(status.resyncs, 1);
  EXPECT_EQ(status.state, MirrorStatus::State::kLive);
  EXPECT_EQ(status.behind, 0);
  ExpectSameLookup(*client, *mirror, LookupQuery::Of("world", "a"), 0);
}

TEST(MirrorFollowTest, AMemoryStoreRestartedIsAnotherTreeAndIsResynced) {
  auto first = StartMirrorServer();
  TcpProxy proxy(first->port());
  auto client = ConnectTo(proxy.port());
  ASSERT_OK(client->PutStatic("world", "", RigidTransform::Identity()).status());
  for (int i = 0; i < 5; ++i) {
    ASSERT_OK(client->PutStatic(absl::StrCat("old", i), "world", Yaw(0, i, 0, 0)).status());
  }
  std::unique_ptr<Mirror> mirror = Mirror::Start(*client, Quick());
  ASSERT_OK(mirror->WaitUntilSynced(absl::Now() + absl::Seconds(10)));
  const std::string incarnation = mirror->status().incarnation;
  first->Shutdown(absl::ZeroDuration());
  first.reset();

  // A new server, another tree, whose revisions pass the mirror's.
  auto second = StartMirrorServer();
  auto direct = ConnectTo(second->port());
  ASSERT_OK(direct->PutStatic("world", "", RigidTransform::Identity()).status());
  for (int i = 0; i < 9; ++i) {
    ASSERT_OK(direct->PutStatic(absl::StrCat("new", i), "world", Yaw(0, 0, i, 0)).status());
  }
  proxy.SetBackend(second->port());
  ASSERT_NO_FATAL_FAILURE(ExpectMirrorEqualsServer(*second, *mirror));
  MirrorStatus status = mirror->status();
  EXPECT_NE(status.incarnation, incarnation);
  EXPECT_EQ(status.resyncs, 1);
  EXPECT_EQ(mirror->Lookup("world", "old1").status().code(), absl::StatusCode::kNotFound);
  ExpectSameLookup(*client, *mirror, LookupQuery::Of("world", "new3"), 0);
}

TEST(MirrorFollowTest, AFileStoreRestartedIsTheSameTreeAndIsResumed) {
  const std::string path =
      absl::StrCat(::testing::TempDir(), "/frametree-mirror-", getpid(), ".db");
  std::remove(path.c_str());
  server::ServerOptions options;
  options.store = path;
  auto first = StartMirrorServer(options);
  TcpProxy proxy(first->port());
  auto client = ConnectTo(proxy.port());
  ASSERT_OK(client->PutStatic("world", "", RigidTransform::Identity()).status());
  ASSERT_OK(client->PutSample("arm", "world", Yaw(0.2, 1, 0, 0), 1'000'000'000).status());
  std::unique_ptr<Mirror> mirror = Mirror::Start(*client, Quick());
  ASSERT_OK(mirror->WaitUntilSynced(absl::Now() + absl::Seconds(10)));
  const std::string incarnation = mirror->status().incarnation;
  first->Shutdown(absl::ZeroDuration());
  first.reset();

  auto second = StartMirrorServer(options);
  proxy.SetBackend(second->port());
  auto direct = ConnectTo(second->port());  // writes are not retried: not through the switch
  ASSERT_OK(direct->PutSample("arm", "world", Yaw(0.3, 2, 0, 0), 2'000'000'000).status());
  ASSERT_NO_FATAL_FAILURE(ExpectMirrorEqualsServer(*second, *mirror));
  MirrorStatus status = mirror->status();
  EXPECT_EQ(status.incarnation, incarnation);
  EXPECT_EQ(status.resyncs, 0);
  EXPECT_GE(status.reconnects, 1);
  // The history from before the restart and after it, interpolated as the server does.
  ExpectSameLookup(*client, *mirror, LookupQuery::Of("world", "arm", LookupTime::At(1'500'000'000)),
                   0);
  second.reset();
  std::remove(path.c_str());
  std::remove((path + "-wal").c_str());
  std::remove((path + "-shm").c_str());
}

}  // namespace
}  // namespace frametree
