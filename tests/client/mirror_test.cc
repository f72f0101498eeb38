// frametree::Mirror against a real in-process server over TCP: its reads equal the server's at
// the same revision (a random property test over every kind of change), read-your-write with
// WaitForRevision, every read method, and the errors of reads the mirror cannot answer.
#include "client/mirror.h"

#include <numbers>
#include <random>
#include <string>
#include <variant>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "gtest/gtest.h"
#include "tests/client/mirror_test_util.h"
#include "wire/error_detail.h"

namespace frametree {
namespace {

using testing::ConnectTo;
using testing::ExpectSameBits;
using testing::ExpectSameLookup;
using testing::ExpectSameTree;
using testing::StartMirrorServer;
using testing::Yaw;

constexpr TimeNs kMs = 1'000'000;

server::ServerOptions Options() {
  server::ServerOptions options;
  options.service.ttl_sweep_interval = absl::ZeroDuration();
  return options;
}

TEST(MirrorTest, AnswersAsTheServerAndReadsItsOwnWrites) {
  auto server = StartMirrorServer(Options());
  auto client = ConnectTo(server->port());
  ASSERT_OK(client->PutStatic("world", "", RigidTransform::Identity()).status());
  ASSERT_OK(client->PutStatic("base", "world", Yaw(std::numbers::pi / 3, 1, 2, 3)).status());
  for (int k = 0; k < 5; ++k) {
    ASSERT_OK(client->PutSample("arm", "base", Yaw(0.1 * k, k, 0, 0), 1'000 * kMs + k * 10 * kMs)
                  .status());
  }
  std::unique_ptr<Mirror> mirror = Mirror::Start(*client);
  ASSERT_OK(mirror->WaitUntilSynced(absl::Now() + absl::Seconds(10)));
  EXPECT_EQ(mirror->revision(), server->service().tree().revision());

  // A write through the client, then read from the mirror once it has the revision.
  absl::StatusOr<WriteResult> w = client->PutStatic("tool", "arm", Yaw(0.5, 0, 0, 0.2));
  ASSERT_OK(w.status());
  ASSERT_OK(mirror->WaitForRevision(w->revision, absl::Now() + absl::Seconds(10)));
  absl::StatusOr<LookupResult> X_WT = mirror->Lookup("world", "tool");
  ASSERT_OK(X_WT.status());
  EXPECT_EQ(X_WT->revision, w->revision);
  absl::StatusOr<LookupResult> X_WT_server = client->Lookup("world", "tool");
  ASSERT_OK(X_WT_server.status());
  ExpectSameBits(X_WT->X_TS, X_WT_server->X_TS, "latest X_world_tool");

  // Every mode, through the shared comparison.
  for (const LookupTime& time :
       {LookupTime::Latest(), LookupTime::LatestCommon(), LookupTime::At(1'015 * kMs),
        LookupTime::At(1'000 * kMs), LookupTime::At(900 * kMs)}) {
    for (Interpolation interpolation : {Interpolation::kScLerp, Interpolation::kSlerpLerp}) {
      LookupQuery q = LookupQuery::Of("world", "tool", time);
      q.interpolation = interpolation;
      q.include_path = true;
      ExpectSameLookup(*client, *mirror, q, w->revision);
      ExpectSameLookup(*client, *mirror, q, w->revision - 1);
    }
  }
  LookupQuery travel = LookupQuery::Of("tool", "tool", LookupTime::At(1'010 * kMs));
  travel.fixed_frame = "base";
  travel.source_time_ns = 1'030 * kMs;
  ExpectSameLookup(*client, *mirror, travel, 0);
  ExpectSameLookup(*client, *mirror, LookupQuery::Of("world", "nowhere"), 0);
  ExpectSameLookup(*client, *mirror, LookupQuery::Of("world", "bad//name"), 0);

  // Batch, compose, apply, list, get: the client's answers.
  std::vector<LookupQuery> queries = {LookupQuery::Of("world", "arm"),
                                      LookupQuery::Of("base", "nowhere"),
                                      LookupQuery::Of("arm", "tool", LookupTime::At(1'005 * kMs))};
  absl::StatusOr<LookupBatchResult> batch = mirror->LookupBatch(queries);
  absl::StatusOr<LookupBatchResult> batch_server = client->LookupBatch(queries);
  ASSERT_OK(batch.status());
  ASSERT_OK(batch_server.status());
  EXPECT_EQ(batch->revision, batch_server->revision);
  ASSERT_EQ(batch->results.size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    ASSERT_EQ(batch->results[i].ok(), batch_server->results[i].ok()) << i;
    if (batch->results[i].ok()) {
      ExpectSameBits(batch->results[i]->X_TS, batch_server->results[i]->X_TS, "batch");
    } else {
      EXPECT_EQ(batch->results[i].status().message(), batch_server->results[i].status().message());
      EXPECT_EQ(wire::DetailOf(batch->results[i].status()).field(), "lookups[1].source_frame");
    }
  }
  std::vector<ComposeTerm> terms = {ComposeTerm{LookupQuery::Of("world", "arm"), false},
                                    ComposeTerm{Yaw(0.2, 1, 1, 1), true},
                                    ComposeTerm{LookupQuery::Of("base", "tool"), true}};
  absl::StatusOr<TransformResult> product = mirror->Compose(terms);
  absl::StatusOr<TransformResult> product_server = client->Compose(terms);
  ASSERT_OK(product.status());
  ASSERT_OK(product_server.status());
  ExpectSameBits(product->X, product_server->X, "compose");
  EXPECT_EQ(product->revision, product_server->revision);

  const std::vector<Vector3> points = {{1, 2, 3}, {-4, 5.5, 0.25}};
  const std::vector<Vector3> vectors = {{0, 0, 1}};
  const std::vector<RigidTransform> poses = {Yaw(1.0, 0, 1, 0)};
  ComposeTerm X_WT_term{LookupQuery::Of("world", "tool"), false};
  absl::StatusOr<ApplyResult> applied = mirror->Apply(X_WT_term, points, vectors, poses);
  absl::StatusOr<ApplyResult> applied_server = client->Apply(X_WT_term, points, vectors, poses);
  ASSERT_OK(applied.status());
  ASSERT_OK(applied_server.status());
  ExpectSameBits(applied->X_AB, applied_server->X_AB, "apply X_AB");
  for (size_t i = 0; i < points.size(); ++i) {
    EXPECT_EQ(applied->points_A[i].x, applied_server->points_A[i].x);
    EXPECT_EQ(applied->points_A[i].y, applied_server->points_A[i].y);
    EXPECT_EQ(applied->points_A[i].z, applied_server->points_A[i].z);
  }
  EXPECT_EQ(applied->vectors_A[0].z, applied_server->vectors_A[0].z);
  ExpectSameBits(applied->poses_A[0], applied_server->poses_A[0], "apply pose");

  absl::StatusOr<FrameList> list = mirror->ListFrames();
  absl::StatusOr<FrameList> list_server = client->ListFrames();
  ASSERT_OK(list.status());
  ASSERT_OK(list_server.status());
  ASSERT_EQ(list->frames.size(), list_server->frames.size());
  for (size_t i = 0; i < list->frames.size(); ++i) {
    const FrameInfo& a = list->frames[i];
    const FrameInfo& b = list_server->frames[i];
    EXPECT_EQ(a.name, b.name);
    EXPECT_EQ(a.parent, b.parent);
    EXPECT_EQ(a.depth, b.depth);
    EXPECT_EQ(a.sample_count, b.sample_count);
    EXPECT_EQ(a.newest_stamp_ns, b.newest_stamp_ns);
    ExpectSameBits(a.X_PC, b.X_PC, a.name);
  }
  absl::StatusOr<FrameAt> arm = mirror->GetFrame("arm");
  ASSERT_OK(arm.status());
  EXPECT_EQ(arm->frame.sample_count, 5);
  EXPECT_EQ(arm->frame.oldest_stamp_ns, 1'000 * kMs);
  absl::StatusOr<FrameAt> none = mirror->GetFrame("nowhere");
  EXPECT_EQ(none.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(wire::DetailOf(none.status()).frame(), "nowhere");

  // A revision the mirror has not got, and one it no longer keeps.
  EXPECT_EQ(mirror->Lookup(LookupQuery::Of("world", "tool"), w->revision + 5).status().code(),
            absl::StatusCode::kOutOfRange);
  absl::Status waited =
      mirror->WaitForRevision(w->revision + 5, absl::Now() + absl::Milliseconds(50));
  EXPECT_EQ(waited.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_NE(waited.message().find(absl::StrCat("not yet at ", w->revision + 5)), std::string::npos);

  // A mirror made from a channel (with a Client of its own) answers the same.
  std::unique_ptr<Mirror> from_channel = Mirror::Start(grpc::CreateChannel(
      absl::StrCat("127.0.0.1:", server->port()), grpc::InsecureChannelCredentials()));
  ASSERT_OK(from_channel->WaitForRevision(w->revision, absl::Now() + absl::Seconds(10)));
  ExpectSameBits(from_channel->Lookup("world", "tool")->X_TS, X_WT->X_TS, "from a channel");

  MirrorStatus status = mirror->status();
  EXPECT_EQ(status.state, MirrorStatus::State::kLive);
  EXPECT_EQ(status.revision, w->revision);
  EXPECT_EQ(status.frames, 4);
  EXPECT_GT(status.approximate_bytes, 0u);
  EXPECT_FALSE(status.incarnation.empty());
}

TEST(MirrorTest, ReadsFailUntilTheFirstSync) {
  // Nothing listens on this port: the mirror keeps trying, and says so.
  auto client = ConnectTo(1);
  MirrorOptions options;
  options.initial_backoff = absl::Milliseconds(10);
  std::unique_ptr<Mirror> mirror = Mirror::Start(*client, options);
  absl::Status synced = mirror->WaitUntilSynced(absl::Now() + absl::Milliseconds(300));
  EXPECT_EQ(synced.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_NE(synced.message().find("no copy of the tree yet"), std::string::npos) << synced;
  absl::StatusOr<LookupResult> X = mirror->Lookup("a", "b");
  EXPECT_EQ(X.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(mirror->status().state, MirrorStatus::State::kConnecting);
  EXPECT_GT(mirror->status().reconnects, 0);
}

// Random batches of every kind of change; after each revision, the mirror's copy at that
// revision equals the server's tree at it, every sample bit for bit, and so do lookups.
TEST(MirrorTest, EqualsTheServerAtEveryRevisionOfRandomBatches) {
  server::ServerOptions options = Options();
  options.service.ttl_sweep_interval = absl::Milliseconds(20);  // expiries happen on their own
  auto server = StartMirrorServer(options);
  auto client = ConnectTo(server->port());
  ASSERT_OK(client->PutStatic("world", "", RigidTransform::Identity()).status());
  std::unique_ptr<Mirror> mirror = Mirror::Start(*client);
  ASSERT_OK(mirror->WaitUntilSynced(absl::Now() + absl::Seconds(10)));
  // And a mirror of f1's subtree, which frames enter and leave as they are re-parented.
  MirrorOptions sub_options;
  sub_options.root = "f1";
  std::unique_ptr<Mirror> sub = Mirror::Start(*client, sub_options);
  int sub_compared = 0;

  std::mt19937 rng(20261222);
  auto uniform = [&](int n) { return static_cast<int>(rng() % static_cast<unsigned>(n)); };
  auto real = [&](double lo, double hi) {
    return std::uniform_real_distribution<double>(lo, hi)(rng);
  };
  auto name = [&] {
    return uniform(8) == 0 ? std::string("world") : absl::StrCat("f", uniform(14));
  };
  auto pose = [&] { return Yaw(real(-3, 3), real(-2, 2), real(-2, 2), real(-2, 2)); };
  const TimeNs t0 = absl::ToUnixNanos(absl::Now());
  int64_t checked = server->service().tree().revision();
  int committed = 0;
  int seen[6] = {};  // of each ChangeKind
  int moves = 0;
  std::vector<std::string> names;
  for (int i = 0; i < 14; ++i) names.push_back(absl::StrCat("f", i));

  for (int round = 0; round < 800; ++round) {
    WriteBatch batch;
    batch.authority = absl::StrCat("writer", uniform(3));
    const int ops = 1 + uniform(2);
    for (int k = 0; k < ops; ++k) {
      const std::string frame = absl::StrCat("f", uniform(14));
      switch (uniform(9)) {
        case 0: {  // static pose (creates, updates, retypes, re-parents)
          batch.ops.push_back(
              PutFrame{frame, name(), FrameKind::kStatic, {PoseInput{{}, pose()}}, {}, {}});
          break;
        }
        case 1:
        case 2:
        case 3: {  // samples: new, late, corrections of an existing stamp
          absl::StatusOr<FrameRecord> now =
              server->service().tree().snapshot()->GetFrame(frame, false);
          PutFrame put{frame,
                       now.ok() && uniform(6) != 0 ? now->parent : name(),
                       FrameKind::kDynamic,
                       {},
                       {},
                       {}};
          const int n = 1 + uniform(3);
          for (int s = 0; s < n; ++s) {
            put.poses.push_back(PoseInput{t0 + (round - uniform(6)) * 10 * kMs, pose()});
          }
          if (uniform(5) == 0) put.ttl_ns = uniform(2) == 0 ? 40 * kMs : 0;
          if (uniform(6) == 0)
            put.history = HistoryLimits{(20 + uniform(60)) * 10 * kMs, 2 + uniform(8)};
          batch.ops.push_back(std::move(put));
          break;
        }
        case 4:
        case 5: {  // moves, in the parent or in the frame
          MoveFrame move;
          move.name = frame;
          move.delta = pose();
          move.side = uniform(2) == 0 ? MoveFrame::Side::kInParent : MoveFrame::Side::kInFrame;
          if (uniform(2) == 0) move.stamp_ns = t0 + round * 10 * kMs + 5 * kMs;
          batch.ops.push_back(move);
          break;
        }
        case 6: {  // deletes (whole subtrees)
          batch.ops.push_back(DeleteFrame{frame, true});
          break;
        }
        case 7: {  // re-parent, keeping the kind
          absl::StatusOr<FrameRecord> now =
              server->service().tree().snapshot()->GetFrame(frame, false);
          if (!now.ok()) break;
          PutFrame put{frame, name(), now->kind, {}, {}, {}};
          if (now->kind == FrameKind::kStatic) put.poses.push_back(PoseInput{{}, pose()});
          batch.ops.push_back(std::move(put));
          break;
        }
        default: {  // limits only: trims the history in place
          absl::StatusOr<FrameRecord> now =
              server->service().tree().snapshot()->GetFrame(frame, false);
          if (!now.ok() || now->kind != FrameKind::kDynamic) break;
          PutFrame put{frame, now->parent, FrameKind::kDynamic, {}, {}, {}};
          put.history = HistoryLimits{(5 + uniform(40)) * 10 * kMs, 1 + uniform(6)};
          batch.ops.push_back(std::move(put));
          break;
        }
      }
    }
    if (batch.ops.empty()) continue;
    if (client->PutFrames(batch).ok()) ++committed;
    if (round % 40 == 39) absl::SleepFor(absl::Milliseconds(60));  // let TTLs run out

    // Every revision since the last check (writes and the sweeper's expiries).
    const int64_t newest = server->service().tree().revision();
    ASSERT_OK(mirror->WaitForRevision(newest, absl::Now() + absl::Seconds(10)));
    for (int64_t r = checked + 1; r <= newest; ++r) {
      absl::StatusOr<std::shared_ptr<const Snapshot>> want = server->service().tree().SnapshotAt(r);
      absl::StatusOr<std::shared_ptr<const Snapshot>> got = mirror->snapshot(r);
      ASSERT_OK(want.status());
      ASSERT_OK(got.status());
      ExpectSameTree(**want, **got, r);
      // The subtree mirror holds f1's subtree at r (frames brought in below a re-parented frame
      // keep the authority and revision of that re-parenting: not compared).
      ASSERT_OK(sub->WaitForRevision(r, absl::Now() + absl::Seconds(10)));
      absl::StatusOr<std::shared_ptr<const Snapshot>> got_sub = sub->snapshot(r);
      ASSERT_OK(got_sub.status());
      if ((*want)->Contains("f1")) {
        absl::StatusOr<std::vector<FrameRecord>> names = (*want)->ListFrames("f1");
        std::vector<std::string> brought;
        for (const FrameRecord& f : *names) brought.push_back(f.name);
        ExpectSameTree(**want, **got_sub, r, "f1", brought);
        ++sub_compared;
      } else {
        EXPECT_EQ((*got_sub)->frame_count(), 0) << "revision " << r;
      }
      if ((*want)->event() != nullptr) {
        for (const FrameChange& change : (*want)->event()->changes) {
          seen[static_cast<int>(change.kind)] += 1;
        }
        for (const FrameOp& op : (*want)->event()->batch.ops) {
          moves += std::holds_alternative<MoveFrame>(op) ? 1 : 0;
        }
      }
      if (HasFatalFailure() || HasNonfatalFailure()) return;
      for (int q = 0; q < 3; ++q) {
        const LookupTime times[] = {LookupTime::Latest(), LookupTime::LatestCommon(),
                                    LookupTime::At(t0 + (round - uniform(8)) * 10 * kMs)};
        LookupQuery query = LookupQuery::Of(names[uniform(14)], names[uniform(14)], times[q]);
        query.interpolation = uniform(2) == 0 ? Interpolation::kScLerp : Interpolation::kSlerpLerp;
        ExpectSameLookup(*client, *mirror, query, r);
      }
    }
    checked = newest;
  }
  EXPECT_GT(committed, 200);
  EXPECT_GT(sub_compared, 50);
  EXPECT_EQ(sub->status().resyncs, 0);
  // Every kind of change went through the mirror: created, updated, re-parented, retyped,
  // deleted, expired; and moves.
  for (int kind = 0; kind < 6; ++kind) EXPECT_GT(seen[kind], 0) << "change kind " << kind;
  EXPECT_GT(moves, 0);
  EXPECT_EQ(mirror->status().resyncs, 0);
  // The sweeper expired frames on its own at least once.
  EXPECT_GT(server->service().tree().revision(), committed + 1);
}

// A mirror that keeps less history than the server: the newest samples answer as the server
// does, an older time is OUT_OF_RANGE and says the mirror dropped it.
TEST(MirrorTest, AMirrorKeepingLessHistorySaysSoInItsErrors) {
  auto server = StartMirrorServer(Options());
  auto client = ConnectTo(server->port());
  ASSERT_OK(client->PutStatic("world", "", RigidTransform::Identity()).status());
  for (int k = 0; k < 20; ++k) {
    ASSERT_OK(client->PutSample("arm", "world", Yaw(0.05 * k, k, 0, 0), 1'000 * kMs + k * 10 * kMs)
                  .status());
  }
  MirrorOptions options;
  options.max_history = HistoryLimits{kDefaultHistoryWindowNs, 5};
  std::unique_ptr<Mirror> mirror = Mirror::Start(*client, options);
  ASSERT_OK(mirror->WaitUntilSynced(absl::Now() + absl::Seconds(10)));
  for (int k = 20; k < 30; ++k) {  // appended after the first copy: trimmed the same way
    ASSERT_OK(client->PutSample("arm", "world", Yaw(0.05 * k, k, 0, 0), 1'000 * kMs + k * 10 * kMs)
                  .status());
  }
  ASSERT_OK(mirror->WaitForRevision(server->service().tree().revision(),
                                    absl::Now() + absl::Seconds(10)));
  absl::StatusOr<FrameAt> arm = mirror->GetFrame("arm");
  ASSERT_OK(arm.status());
  EXPECT_EQ(arm->frame.sample_count, 5);
  EXPECT_EQ(arm->frame.oldest_stamp_ns, 1'000 * kMs + 25 * 10 * kMs);
  ExpectSameLookup(*client, *mirror, LookupQuery::Of("world", "arm"), 0);
  ExpectSameLookup(*client, *mirror,
                   LookupQuery::Of("world", "arm", LookupTime::At(1'000 * kMs + 275 * kMs)), 0);
  absl::StatusOr<LookupResult> old =
      mirror->Lookup("world", "arm", LookupTime::At(1'000 * kMs + 55 * kMs));
  EXPECT_EQ(old.status().code(), absl::StatusCode::kOutOfRange);
  EXPECT_NE(old.status().message().find("MirrorOptions::max_history"), std::string::npos)
      << old.status();
  // The server has it.
  ASSERT_OK(client->Lookup("world", "arm", LookupTime::At(1'000 * kMs + 55 * kMs)).status());
}

// A history replaced whole in place (its limits changed) on a frame with a time-to-live and a
// child: followed without a resync, TTL and child kept.
TEST(MirrorTest, LimitsChangedInPlaceAreFollowedWithoutAResync) {
  auto server = StartMirrorServer(Options());
  auto client = ConnectTo(server->port());
  ASSERT_OK(client->PutStatic("world", "", RigidTransform::Identity()).status());
  PutFrame arm{"arm", "world", FrameKind::kDynamic, {}, TimeNs{3'600'000'000'000}, {}};
  for (int k = 0; k < 8; ++k)
    arm.poses.push_back(PoseInput{1'000 * kMs + k * kMs, Yaw(k, k, 0, 0)});
  WriteBatch first;
  first.ops.push_back(arm);
  ASSERT_OK(client->PutFrames(first).status());
  ASSERT_OK(client->PutStatic("tool", "arm", Yaw(0.1, 0, 0, 1)).status());
  std::unique_ptr<Mirror> mirror = Mirror::Start(*client);
  ASSERT_OK(mirror->WaitUntilSynced(absl::Now() + absl::Seconds(10)));
  WriteBatch limits;
  limits.ops.push_back(PutFrame{
      "arm", "world", FrameKind::kDynamic, {}, {}, HistoryLimits{kDefaultHistoryWindowNs, 3}});
  absl::StatusOr<WriteResult> w = client->PutFrames(limits);
  ASSERT_OK(w.status());
  ASSERT_OK(mirror->WaitForRevision(w->revision, absl::Now() + absl::Seconds(10)));
  ExpectSameTree(*server->service().tree().snapshot(), **mirror->snapshot(), w->revision);
  EXPECT_EQ(mirror->GetFrame("arm")->frame.sample_count, 3);
  EXPECT_EQ(mirror->GetFrame("arm")->frame.ttl_ns, TimeNs{3'600'000'000'000});
  ExpectSameLookup(*client, *mirror, LookupQuery::Of("world", "tool"), 0);
  EXPECT_EQ(mirror->status().resyncs, 0);
  EXPECT_TRUE(mirror->status().last_error.ok()) << mirror->status().last_error;
}

// A first sync larger than any one message: 300 frames and one history of 40,000 samples
// (about 3.6 MiB alone) arrive in parts of at most 2 MiB, the long history across parts, and
// the copy is the server's, sample for sample.
TEST(MirrorTest, ABigFirstSyncComesInBoundedPartsAndIsSwappedInWhole) {
  auto server = StartMirrorServer(Options());
  auto client = ConnectTo(server->port());
  ASSERT_OK(client->PutStatic("world", "", RigidTransform::Identity()).status());
  constexpr int kLong = 40'000;
  for (int part = 0; part < 4; ++part) {
    PutFrame put{"long", "world", FrameKind::kDynamic, {}, {}, HistoryLimits{INT64_MAX / 2, kLong}};
    for (int k = 0; k < kLong / 4; ++k) {
      const int i = part * (kLong / 4) + k;
      put.poses.push_back(PoseInput{1'000 * kMs + i * kMs, Yaw(1e-4 * i, i * 1e-3, 0, 0)});
    }
    WriteBatch batch;
    batch.ops.push_back(std::move(put));
    ASSERT_OK(client->PutFrames(batch).status());
  }
  WriteBatch many;
  for (int i = 0; i < 300; ++i) {
    PutFrame put{absl::StrCat("d", i), "world", FrameKind::kDynamic, {}, {}, {}};
    for (int k = 0; k < 100; ++k)
      put.poses.push_back(PoseInput{1'000 * kMs + k * kMs, Yaw(k, i, 0, 0)});
    many.ops.push_back(std::move(put));
  }
  ASSERT_OK(client->PutFrames(many).status());
  const int64_t revision = server->service().tree().revision();

  // The stream as a mirror receives it: every part bounded, the long history continued.
  grpc::ClientContext context;
  v1::WatchTreeRequest request;
  request.set_mirror(true);
  auto stream = client->stub().WatchTree(&context, request);
  v1::WatchTreeEvent event;
  size_t largest = 0, parts = 0, long_pieces = 0;
  int64_t long_samples = 0;
  while (stream->Read(&event)) {
    ASSERT_TRUE(event.snapshot());
    largest = std::max(largest, event.ByteSizeLong());
    ++parts;
    for (const v1::FrameChange& change : event.changes()) {
      EXPECT_TRUE(change.full());
      if (change.frame().name() == "long") {
        ++long_pieces;
        long_samples += change.history_size();
      }
    }
    if (event.snapshot_complete()) break;
  }
  context.TryCancel();
  (void)stream->Finish();
  EXPECT_LE(largest, size_t{2} << 20);
  EXPECT_GE(parts, 3u);
  EXPECT_GE(long_pieces, 2u);
  EXPECT_EQ(long_samples, kLong);

  std::unique_ptr<Mirror> mirror = Mirror::Start(*client);
  ASSERT_OK(mirror->WaitForRevision(revision, absl::Now() + absl::Seconds(30)));
  absl::StatusOr<std::shared_ptr<const Snapshot>> copy = mirror->snapshot();
  ASSERT_OK(copy.status());
  ExpectSameTree(*server->service().tree().snapshot(), **copy, revision);
  MirrorStatus status = mirror->status();
  EXPECT_LE(status.largest_message_bytes, int64_t{2} << 20);
  EXPECT_GT(status.first_sync, absl::ZeroDuration());
  ExpectSameLookup(*client, *mirror,
                   LookupQuery::Of("world", "long", LookupTime::At(1'000 * kMs + 12'345'678)), 0);
}

}  // namespace
}  // namespace frametree
