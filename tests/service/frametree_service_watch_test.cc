// FrameTreeService over a real channel: WatchTree and WatchTransform, their fan-out and limits.
#include <grpcpp/generic/generic_stub.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <future>
#include <limits>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "frametree_service_fixture.h"
#include "service_test_util.h"

namespace frametree::testing {
namespace {

// ------------------------------------------------------------------------------- watches

TEST_F(FrameTreeServiceTest, WatchTreeSendsSnapshotThenEveryRevisionInOrder) {
  PutSmallTree();
  grpc::ClientContext context;
  v1::WatchTreeRequest request;
  auto reader = stub_->WatchTree(&context, request);
  v1::WatchTreeEvent event;
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_TRUE(event.snapshot());
  EXPECT_EQ(event.revision(), 1);
  EXPECT_EQ(event.changes_size(), 4);
  for (int i = 0; i < 5; ++i) {
    EXPECT_GRPC_OK(Put(Static("base", "world", Translation(i, 0, 0))));
  }
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(reader->Read(&event));
    EXPECT_EQ(event.revision(), 2 + i);
    ASSERT_EQ(event.changes_size(), 1);
    EXPECT_EQ(event.changes(0).frame().name(), "base");
    EXPECT_EQ(event.changes(0).kind(), v1::FrameChange::KIND_UPDATED);
    EXPECT_NEAR(event.changes(0).frame().pose().translation().x(), i, kTol);
  }
  context.TryCancel();
  while (reader->Read(&event)) {
  }
  EXPECT_EQ(reader->Finish().error_code(), StatusCode::CANCELLED);
}

TEST_F(FrameTreeServiceTest, WatchTreeResumesAfterRevisionAndFiltersSubtree) {
  PutSmallTree();
  for (int i = 0; i < 3; ++i)
    EXPECT_GRPC_OK(Put(Static("moon_base", "moon", Translation(i, 0, 0))));
  EXPECT_GRPC_OK(Put(Static("arm", "base", Translation(7, 0, 0))));  // revision 5
  grpc::ClientContext context;
  v1::WatchTreeRequest request;
  request.set_start_after_revision(2);
  request.set_root("moon");
  auto reader = stub_->WatchTree(&context, request);
  v1::WatchTreeEvent event;
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.revision(), 3);
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.revision(), 4);  // revision 5 touches only world's subtree: not sent
  EXPECT_GRPC_OK(Put(Static("moon_base", "moon", Translation(9, 0, 0))));  // revision 6
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.revision(), 6);
  context.TryCancel();
  while (reader->Read(&event)) {
  }
  reader->Finish();
}

TEST_F(FrameTreeServiceTest, WatchTreeFromCompactedRevisionIsOutOfRange) {
  server::ServerOptions options;
  options.tree.retained_revisions = 2;
  StartServer(options);
  PutSmallTree();
  for (int i = 0; i < 4; ++i) EXPECT_GRPC_OK(Put(Static("base", "world", Translation(i, 0, 0))));
  grpc::ClientContext context;
  v1::WatchTreeRequest request;
  request.set_start_after_revision(1);
  auto reader = stub_->WatchTree(&context, request);
  v1::WatchTreeEvent event;
  EXPECT_FALSE(reader->Read(&event));
  EXPECT_EQ(reader->Finish().error_code(), StatusCode::OUT_OF_RANGE);
}

TEST_F(FrameTreeServiceTest, WatchTransformSendsCurrentThenPathChangesOnly) {
  PutSmallTree();
  grpc::ClientContext context;
  v1::WatchTransformRequest request;
  request.mutable_lookup()->set_target_frame("world");
  request.mutable_lookup()->set_source_frame("arm");
  auto reader = stub_->WatchTransform(&context, request);
  v1::WatchTransformEvent event;
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.value().revision(), 1);
  EXPECT_NEAR(event.value().transform().translation().x(), 2, kTol);
  EXPECT_GRPC_OK(Put(Static("elsewhere", "moon", Translation(1, 1, 1))));  // off the path
  EXPECT_GRPC_OK(Put(Static("base", "world", Translation(10, 0, 0))));     // on the path
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.value().revision(), 3);
  EXPECT_NEAR(event.value().transform().translation().x(), 11, kTol);
  // Deleting a frame of the path: an error event, then a value again once it is back.
  v1::DeleteFramesRequest del;
  del.add_names("arm");
  v1::DeleteFramesResponse deleted;
  {
    grpc::ClientContext c;
    EXPECT_GRPC_OK(stub_->DeleteFrames(&c, del, &deleted));
  }
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.error().code(), static_cast<int>(StatusCode::NOT_FOUND));
  EXPECT_GRPC_OK(Put(Static("arm", "base", Translation(0, 0, 0))));
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_NEAR(event.value().transform().translation().x(), 10, kTol);
  context.TryCancel();
  while (reader->Read(&event)) {
  }
  reader->Finish();
}

TEST_F(FrameTreeServiceTest, WatchTransformDeadbandSuppressesSmallMoves) {
  PutSmallTree();
  grpc::ClientContext context;
  v1::WatchTransformRequest request;
  request.mutable_lookup()->set_target_frame("world");
  request.mutable_lookup()->set_source_frame("base");
  request.set_deadband_distance_m(0.5);
  request.set_deadband_angle_rad(0.1);
  auto reader = stub_->WatchTransform(&context, request);
  v1::WatchTransformEvent event;
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_GRPC_OK(Put(Static("base", "world", Translation(1.1, 2, 3))));  // 0.1 m: inside
  EXPECT_GRPC_OK(Put(Static("base", "world", Translation(2, 2, 3))));    // 1 m: outside
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.value().revision(), 3);
  context.TryCancel();
  while (reader->Read(&event)) {
  }
  reader->Finish();
}

TEST_F(FrameTreeServiceTest, WatchTransformRejectsBadRequests) {
  grpc::ClientContext context;
  v1::WatchTransformRequest request;
  auto reader = stub_->WatchTransform(&context, request);
  v1::WatchTransformEvent event;
  EXPECT_FALSE(reader->Read(&event));
  EXPECT_GRPC_ERROR(reader->Finish(), StatusCode::INVALID_ARGUMENT, "lookup");
}

// Streams of one pair share each commit's lookup and serialized event on the server; each
// stream still gets every path change, its own deadband, and a stream of another pair its own
// value.
TEST_F(FrameTreeServiceTest, WatchTransformStreamsOfOnePairEachGetEveryChange) {
  PutSmallTree();
  constexpr int kStreams = 8;
  struct Stream {
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientReader<v1::WatchTransformEvent>> reader;
  };
  auto open = [this](Stream& s, const std::string& target, const std::string& source,
                     double deadband_m) {
    v1::WatchTransformRequest request;
    request.mutable_lookup()->set_target_frame(target);
    request.mutable_lookup()->set_source_frame(source);
    request.set_deadband_distance_m(deadband_m);
    if (deadband_m > 0) request.set_deadband_angle_rad(0.1);
    s.reader = stub_->WatchTransform(&s.context, request);
  };
  std::vector<Stream> same(kStreams);
  for (Stream& s : same) open(s, "world", "arm", 0);
  Stream banded, other;
  open(banded, "world", "arm", 5.0);  // the same pair, a 5 m (and 0.1 rad) deadband
  open(other, "base", "arm", 0);      // another pair, below base: never changes here
  v1::WatchTransformEvent event;
  for (Stream* s : {&banded, &other}) {
    ASSERT_TRUE(s->reader->Read(&event));
    EXPECT_EQ(event.value().revision(), 1);
  }
  EXPECT_NEAR(event.value().transform().translation().x(), 1, kTol);  // base <- arm
  for (Stream& s : same) {
    ASSERT_TRUE(s.reader->Read(&event));
    EXPECT_EQ(event.value().revision(), 1);
    EXPECT_NEAR(event.value().transform().translation().x(), 2, kTol);
  }
  // One commit at a time (so that no stream coalesces): moves of base give world <- arm
  // x = 11, 12, 20 (revisions 2..4), a change off the path (5), then x = 31 (6). Every stream of
  // the pair reads each path change and nothing for revision 5; the deadband stream skips
  // revision 3 (1 m from the 11 it was sent).
  struct Step {
    double base_x;  // base's new x (0: the commit off the path)
    int64_t revision;
    double arm_x;  // world <- arm then
    bool banded;   // does the deadband stream get it
  };
  for (const Step& step : {Step{10, 2, 11, true}, Step{11, 3, 12, false}, Step{19, 4, 20, true},
                           Step{0, 5, 0, false}, Step{30, 6, 31, true}}) {
    if (step.base_x == 0) {
      EXPECT_GRPC_OK(Put(Static("elsewhere", "moon", Translation(1, 1, 1))));
      continue;
    }
    EXPECT_GRPC_OK(Put(Static("base", "world", Translation(step.base_x, 2, 3))));
    for (Stream& s : same) {
      ASSERT_TRUE(s.reader->Read(&event));
      EXPECT_EQ(event.value().revision(), step.revision);
      EXPECT_NEAR(event.value().transform().translation().x(), step.arm_x, kTol);
    }
    if (step.banded) {
      ASSERT_TRUE(banded.reader->Read(&event));
      EXPECT_EQ(event.value().revision(), step.revision);
    }
  }
  for (Stream* s : {&banded, &other}) s->context.TryCancel();
  for (Stream& s : same) s.context.TryCancel();
  // The other pair's path (base <- arm) never changed: its stream got nothing more.
  EXPECT_FALSE(other.reader->Read(&event));
  for (Stream* s : {&banded, &other}) s->reader->Finish();
  for (Stream& s : same) {
    while (s.reader->Read(&event)) {
    }
    s.reader->Finish();
  }
}

// Streams over several TCP connections, fanned out by 1, 2 and 3 threads (each thread takes the
// streams of whole connections, --watch_fanout_threads): every stream reads every change, in
// order, whichever thread writes to it, also after one of them has ended.
TEST_F(FrameTreeServiceTest, WatchTransformFanOutOverConnectionsDeliversEveryChange) {
  for (int threads : {1, 2, 3}) {
    SCOPED_TRACE(absl::StrCat(threads, " fan-out thread(s)"));
    server::ServerOptions options;
    options.service.watch_fanout_threads = threads;
    StartServer(options);
    PutSmallTree();
    constexpr int kConnections = 3;
    constexpr int kStreams = 12;
    std::vector<std::unique_ptr<v1::FrameTree::Stub>> stubs;
    for (int c = 0; c < kConnections; ++c) {
      grpc::ChannelArguments args;
      args.SetInt("frametree.test.connection", c);  // a distinct argument: a connection of its own
      stubs.push_back(v1::FrameTree::NewStub(grpc::CreateCustomChannel(
          absl::StrCat("127.0.0.1:", server_->port()), grpc::InsecureChannelCredentials(), args)));
    }
    struct Stream {
      grpc::ClientContext context;
      std::unique_ptr<grpc::ClientReader<v1::WatchTransformEvent>> reader;
      bool open = true;
    };
    std::vector<Stream> streams(kStreams);
    v1::WatchTransformRequest request;
    request.mutable_lookup()->set_target_frame("world");
    request.mutable_lookup()->set_source_frame("arm");
    for (int i = 0; i < kStreams; ++i) {
      streams[i].reader = stubs[i % kConnections]->WatchTransform(&streams[i].context, request);
    }
    v1::WatchTransformEvent event;
    for (Stream& s : streams) {
      ASSERT_TRUE(s.reader->Read(&event));
      EXPECT_EQ(event.value().revision(), 1);
    }
    for (int step = 1; step <= 6; ++step) {
      if (step == 3) {
        // One stream ends; the others go on.
        streams[4].context.TryCancel();
        while (streams[4].reader->Read(&event)) {
        }
        EXPECT_EQ(streams[4].reader->Finish().error_code(), StatusCode::CANCELLED);
        streams[4].open = false;
      }
      EXPECT_GRPC_OK(Put(Static("base", "world", Translation(10.0 * step, 2, 3))));
      for (Stream& s : streams) {
        if (!s.open) continue;
        ASSERT_TRUE(s.reader->Read(&event));
        EXPECT_EQ(event.value().revision(), 1 + step);
        EXPECT_NEAR(event.value().transform().translation().x(), 10.0 * step + 1, kTol);
      }
    }
    for (Stream& s : streams) {
      if (!s.open) continue;
      s.context.TryCancel();
      while (s.reader->Read(&event)) {
      }
      s.reader->Finish();
    }
  }
}

// Watches opened and ended and GetStats calls, on the connections the fan-out writes to, while
// commits go on: with the memory store and with a durable one (its committer fans out), by 1 and
// 2 threads; every stream opened reads its first event and every call is answered. Every call
// has a deadline, so a hang fails the test instead of stalling it. The hub pokes streams without
// holding its lock, since gRPC 1.51 may run a new call's handler (which may call Add or count)
// inside a StartWrite made on a thread of ours; this test guards those paths.
TEST_F(FrameTreeServiceTest, WatchesOpenAndEndWhileCommitsFanOut) {
  for (const bool durable : {false, true}) {
    for (const int threads : {1, 2}) {
      SCOPED_TRACE(absl::StrCat(durable ? "sqlite" : "memory", ", ", threads, " thread(s)"));
      const std::string db =
          absl::StrCat(::testing::TempDir(), "/frametree-fanout-", getpid(), ".db");
      for (const char* suffix : {"", "-wal", "-shm"}) std::remove((db + suffix).c_str());
      server::ServerOptions options;
      options.service.watch_fanout_threads = threads;
      if (durable) options.store = db;
      StartServer(options);
      PutSmallTree();
      constexpr int kConnections = 3;
      std::vector<std::unique_ptr<v1::FrameTree::Stub>> stubs;
      for (int c = 0; c < kConnections; ++c) {
        grpc::ChannelArguments args;
        args.SetInt("frametree.test.connection", c);
        stubs.push_back(v1::FrameTree::NewStub(
            grpc::CreateCustomChannel(absl::StrCat("127.0.0.1:", server_->port()),
                                      grpc::InsecureChannelCredentials(), args)));
      }
      v1::WatchTransformRequest request;
      request.mutable_lookup()->set_target_frame("world");
      request.mutable_lookup()->set_source_frame("arm");
      // Long-lived streams on every connection, so every commit writes to each of them.
      struct Stream {
        grpc::ClientContext context;
        std::unique_ptr<grpc::ClientReader<v1::WatchTransformEvent>> reader;
      };
      std::vector<Stream> standing(6);
      for (size_t i = 0; i < standing.size(); ++i) {
        standing[i].reader = stubs[i % kConnections]->WatchTransform(&standing[i].context, request);
      }
      std::atomic<int> failures{0}, opened{0}, stats{0};
      std::vector<std::thread> readers;
      for (Stream& st : standing) {
        readers.emplace_back([&st] {
          v1::WatchTransformEvent event;
          while (st.reader->Read(&event)) {
          }
        });
      }
      const absl::Time end = absl::Now() + absl::Milliseconds(1500);
      std::thread writer([&] {
        for (int i = 0; absl::Now() < end; ++i) {
          v1::PutFramesRequest put;
          *put.add_operations() = Static("base", "world", Translation(i, 2, 3));
          grpc::ClientContext context;
          context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(10)));
          v1::PutFramesResponse response;
          if (!stubs[i % kConnections]->PutFrames(&context, put, &response).ok()) ++failures;
        }
      });
      std::vector<std::thread> churn;
      for (int c = 0; c < kConnections; ++c) {
        churn.emplace_back([&, c] {
          while (absl::Now() < end) {
            grpc::ClientContext context;
            context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(10)));
            auto reader = stubs[c]->WatchTransform(&context, request);
            v1::WatchTransformEvent event;
            if (!reader->Read(&event)) ++failures;
            context.TryCancel();
            while (reader->Read(&event)) {
            }
            reader->Finish();
            ++opened;
            grpc::ClientContext stats_context;
            stats_context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(10)));
            v1::GetStatsResponse response;
            if (stubs[c]->GetStats(&stats_context, {}, &response).ok()) {
              ++stats;
            } else {
              ++failures;
            }
          }
        });
      }
      writer.join();
      for (std::thread& t : churn) t.join();
      for (Stream& st : standing) st.context.TryCancel();
      for (std::thread& t : readers) t.join();
      for (Stream& st : standing) st.reader->Finish();
      EXPECT_EQ(failures.load(), 0);
      EXPECT_GT(opened.load(), 0);
      EXPECT_GT(stats.load(), 0);
      server_.reset();
      for (const char* suffix : {"", "-wal", "-shm"}) std::remove((db + suffix).c_str());
    }
  }
}

// Single-frame PutFrames from 16 writers at once, each on its own connection, on a SQLite
// store (group commit: the write path's committer thread takes every write queued meanwhile):
// every call is answered OK, the revisions are consecutive without gap or repeat, and every
// write is in the store when the server is restarted on it.
TEST_F(FrameTreeServiceTest, ConcurrentDurableWritersGetConsecutiveRevisions) {
  const std::string db = absl::StrCat(::testing::TempDir(), "/frametree-writers-", getpid(), ".db");
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((db + suffix).c_str());
  server::ServerOptions options;
  options.store = db;
  StartServer(options);
  ASSERT_EQ(PutSmallTree(), 1);
  constexpr int kWriters = 16, kCalls = 40;
  std::vector<std::unique_ptr<v1::FrameTree::Stub>> stubs;
  for (int w = 0; w < kWriters; ++w) {
    grpc::ChannelArguments args;
    args.SetInt("frametree.test.connection", w);
    stubs.push_back(v1::FrameTree::NewStub(grpc::CreateCustomChannel(
        absl::StrCat("127.0.0.1:", server_->port()), grpc::InsecureChannelCredentials(), args)));
  }
  std::vector<std::vector<int64_t>> revisions(kWriters);
  std::atomic<int> failures{0};
  std::vector<std::thread> writers;
  for (int w = 0; w < kWriters; ++w) {
    writers.emplace_back([&, w] {
      for (int i = 0; i < kCalls; ++i) {
        v1::PutFramesRequest put;
        *put.add_operations() = Static(absl::StrCat("w", w), "world", Translation(i, 0, 0));
        grpc::ClientContext context;
        context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(20)));
        // 16 connections open at once: a connect attempt that fails is retried (this tests the
        // write path, not connection setup).
        context.set_wait_for_ready(true);
        v1::PutFramesResponse response;
        const grpc::Status status = stubs[w]->PutFrames(&context, put, &response);
        if (!status.ok()) {
          ++failures;
          ADD_FAILURE() << "writer " << w << ": " << status.error_message();
          continue;
        }
        revisions[w].push_back(response.revision());
      }
    });
  }
  for (std::thread& t : writers) t.join();
  EXPECT_EQ(failures.load(), 0);
  std::vector<int64_t> all;
  for (const auto& r : revisions) {
    EXPECT_TRUE(std::is_sorted(r.begin(), r.end()));  // one call in flight: increasing
    all.insert(all.end(), r.begin(), r.end());
  }
  std::sort(all.begin(), all.end());
  ASSERT_EQ(all.size(), static_cast<size_t>(kWriters * kCalls));
  for (size_t i = 0; i < all.size(); ++i) ASSERT_EQ(all[i], static_cast<int64_t>(i) + 2);
  stubs.clear();
  StartServer(options);  // restarts on the same file
  v1::ListFramesRequest list;
  grpc::ClientContext list_context;
  v1::ListFramesResponse listed;
  ASSERT_TRUE(stub_->ListFrames(&list_context, list, &listed).ok());
  EXPECT_EQ(listed.revision(), 1 + kWriters * kCalls);
  EXPECT_EQ(listed.frames_size(), 4 + kWriters);  // the small tree's and one a writer
  server_.reset();
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((db + suffix).c_str());
}

// The method is registered raw on the server: a request that is not a WatchTransformRequest
// is refused with INVALID_ARGUMENT naming the request.
TEST_F(FrameTreeServiceTest, WatchTransformRejectsUndecodableRequestBytes) {
  grpc::GenericStub generic(server_->grpc_server().InProcessChannel({}));
  const std::string garbage = "\x0a\x7f\x01";  // field 1, 127 bytes announced, 1 present
  grpc::Slice slice(garbage);
  grpc::ByteBuffer request(&slice, 1);
  grpc::ByteBuffer response;
  grpc::ClientContext context;
  std::promise<grpc::Status> done;
  generic.UnaryCall(&context, "/frametree.v1.FrameTree/WatchTransform", grpc::StubOptions(),
                    &request, &response, [&done](grpc::Status s) { done.set_value(s); });
  auto future = done.get_future();
  ASSERT_EQ(future.wait_for(std::chrono::seconds(10)), std::future_status::ready);
  EXPECT_GRPC_ERROR(future.get(), StatusCode::INVALID_ARGUMENT,
                    "request: is not a valid frametree.v1.WatchTransformRequest");
}

TEST_F(FrameTreeServiceTest, TooManyWatchersIsResourceExhausted) {
  server::ServerOptions options;
  options.service.max_watchers = 1;
  StartServer(options);
  PutSmallTree();
  grpc::ClientContext first_context;
  auto first = stub_->WatchTree(&first_context, v1::WatchTreeRequest{});
  v1::WatchTreeEvent event;
  ASSERT_TRUE(first->Read(&event));
  grpc::ClientContext second_context;
  auto second = stub_->WatchTree(&second_context, v1::WatchTreeRequest{});
  EXPECT_FALSE(second->Read(&event));
  EXPECT_GRPC_ERROR(second->Finish(), StatusCode::RESOURCE_EXHAUSTED, "--max_watchers");
  first_context.TryCancel();
  while (first->Read(&event)) {
  }
  first->Finish();
}

TEST_F(FrameTreeServiceTest, ShutdownEndsWatchesWithUnavailable) {
  PutSmallTree();
  grpc::ClientContext context;
  auto reader = stub_->WatchTree(&context, v1::WatchTreeRequest{});
  v1::WatchTreeEvent event;
  ASSERT_TRUE(reader->Read(&event));
  server_->Shutdown(absl::Seconds(2));
  EXPECT_FALSE(reader->Read(&event));
  EXPECT_GRPC_ERROR(reader->Finish(), StatusCode::UNAVAILABLE, "shutting down");
}

}  // namespace
}  // namespace frametree::testing
