// Readers of a mirror never see half a batch: a writer commits batches that set every frame
// b0..b9 to the same translation x = k; readers in four threads of this process, and in a
// second process (mirror_reader), read all ten in one LookupBatch (one revision) and through
// the mirror's snapshot, while updates are applied.
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>

#include <array>
#include <atomic>
#include <cstdio>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "client/mirror.h"
#include "gtest/gtest.h"
#include "tests/client/mirror_test_util.h"

extern char** environ;

namespace frametree {
namespace {

using testing::ConnectTo;
using testing::StartMirrorServer;

constexpr int kFrames = 10;

WriteBatch AllAt(double x) {
  WriteBatch batch;
  for (int i = 0; i < kFrames; ++i) {
    batch.ops.push_back(
        PutFrame{absl::StrCat("b", i),
                 "world",
                 FrameKind::kStatic,
                 {PoseInput{{}, RigidTransform::FromTranslation({x, static_cast<double>(i), 0})}},
                 {},
                 {}});
  }
  return batch;
}

TEST(MirrorConcurrencyTest, ReadersInThreadsAndInAnotherProcessNeverSeeHalfABatch) {
  auto server = StartMirrorServer();
  auto client = ConnectTo(server->port());
  ASSERT_OK(client->PutStatic("world", "", RigidTransform::Identity()).status());
  ASSERT_OK(client->PutFrames(AllAt(0)).status());
  std::unique_ptr<Mirror> mirror = Mirror::Start(*client);
  ASSERT_OK(mirror->WaitUntilSynced(absl::Now() + absl::Seconds(10)));

  // The other process reads for as long as the writer writes (about 2 s).
  std::string out_path = absl::StrCat(::testing::TempDir(), "/mirror-reader-", getpid(), ".txt");
  const std::string address = absl::StrCat("127.0.0.1:", server->port());
  const std::string frames = absl::StrCat(kFrames);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                   0644);
  std::array<char*, 5> args = {
      const_cast<char*>(MIRROR_READER_PATH), const_cast<char*>(address.c_str()),
      const_cast<char*>(frames.c_str()), const_cast<char*>("2500"), nullptr};
  pid_t reader_pid = 0;
  ASSERT_EQ(posix_spawn(&reader_pid, MIRROR_READER_PATH, &actions, nullptr, args.data(), environ),
            0);
  posix_spawn_file_actions_destroy(&actions);

  std::atomic<bool> writing{true};
  std::atomic<long> checks{0}, violations{0};
  absl::Mutex mu;
  std::set<int64_t> revisions;
  std::vector<std::thread> readers;
  std::vector<LookupQuery> queries;
  for (int i = 0; i < kFrames; ++i)
    queries.push_back(LookupQuery::Of("world", absl::StrCat("b", i)));
  for (int t = 0; t < 4; ++t) {
    readers.emplace_back([&, t] {
      std::set<int64_t> seen;
      while (writing.load()) {
        if (t % 2 == 0) {
          absl::StatusOr<LookupBatchResult> batch = mirror->LookupBatch(queries);
          if (!batch.ok()) {
            ++violations;
            continue;
          }
          seen.insert(batch->revision);
          for (const auto& r : batch->results) {
            if (!r.ok() || r->X_TS.translation().x != batch->results[0]->X_TS.translation().x) {
              ++violations;
              break;
            }
          }
        } else {
          // The core's API on one revision of the copy.
          absl::StatusOr<std::shared_ptr<const Snapshot>> snapshot = mirror->snapshot();
          if (!snapshot.ok()) {
            ++violations;
            continue;
          }
          seen.insert((*snapshot)->revision());
          std::optional<double> x;
          for (int i = 0; i < kFrames; ++i) {
            absl::StatusOr<LookupResult> r = (*snapshot)->Lookup("world", absl::StrCat("b", i));
            if (!r.ok() || (x && *x != r->X_TS.translation().x)) {
              ++violations;
              break;
            }
            x = r->X_TS.translation().x;
          }
        }
        ++checks;
      }
      absl::MutexLock lock(&mu);
      revisions.insert(seen.begin(), seen.end());
    });
  }
  const absl::Time end = absl::Now() + absl::Seconds(2);
  int k = 1;
  bool wrote = true;
  for (; absl::Now() < end && wrote; ++k) {
    absl::Status s = client->PutFrames(AllAt(k)).status();
    EXPECT_TRUE(s.ok()) << s;  // not ASSERT: the readers and the other process must be ended
    wrote = s.ok();
  }
  writing = false;
  for (std::thread& t : readers) t.join();
  int status = 0;
  ASSERT_EQ(waitpid(reader_pid, &status, 0), reader_pid);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);

  EXPECT_EQ(violations.load(), 0);
  EXPECT_GT(checks.load(), 1000);
  EXPECT_GT(revisions.size(), 20u) << "the readers saw the mirror change under them";
  long other_checks = -1, other_violations = -1;
  size_t other_revisions = 0;
  FILE* f = std::fopen(out_path.c_str(), "r");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ(std::fscanf(f, "checks %ld violations %ld revisions %zu", &other_checks,
                        &other_violations, &other_revisions),
            3);
  std::fclose(f);
  std::remove(out_path.c_str());
  EXPECT_EQ(other_violations, 0);
  EXPECT_GT(other_checks, 100);
  EXPECT_GT(other_revisions, 10u);
  // And at the end, the mirror holds the last batch.
  ASSERT_OK(mirror->WaitForRevision(server->service().tree().revision(),
                                    absl::Now() + absl::Seconds(10)));
  EXPECT_EQ(mirror->Lookup("world", "b7")->X_TS.translation().x, k - 1);
}

}  // namespace
}  // namespace frametree
