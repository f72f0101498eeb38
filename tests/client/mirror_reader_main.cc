// A second process reading through a mirror while another process writes (for
// mirror_concurrency_test): every batch sets frames b0..b<N-1> to one translation x = k, so a
// read that sees two different x saw half a batch. Prints "checks C violations V revisions R".
//   mirror_reader HOST:PORT FRAMES MILLISECONDS
#include <cstdio>
#include <cstdlib>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "client/client.h"
#include "client/mirror.h"

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: mirror_reader HOST:PORT FRAMES MILLISECONDS\n");
    return 2;
  }
  auto client = frametree::Client::Connect(argv[1]);
  if (!client.ok()) {
    std::fprintf(stderr, "%s\n", client.status().ToString().c_str());
    return 1;
  }
  const int frames = std::atoi(argv[2]);
  const absl::Time end = absl::Now() + absl::Milliseconds(std::atoi(argv[3]));
  std::unique_ptr<frametree::Mirror> mirror = frametree::Mirror::Start(**client);
  if (absl::Status s = mirror->WaitUntilSynced(absl::Now() + absl::Seconds(10)); !s.ok()) {
    std::fprintf(stderr, "%s\n", s.ToString().c_str());
    return 1;
  }
  std::vector<frametree::LookupQuery> queries;
  for (int i = 0; i < frames; ++i) {
    queries.push_back(frametree::LookupQuery::Of("world", absl::StrCat("b", i)));
  }
  long checks = 0, violations = 0;
  std::set<int64_t> revisions;
  while (absl::Now() < end) {
    absl::StatusOr<frametree::LookupBatchResult> batch = mirror->LookupBatch(queries);
    if (!batch.ok()) continue;
    ++checks;
    revisions.insert(batch->revision);
    for (const auto& result : batch->results) {
      if (!result.ok() || result->X_TS.translation().x != batch->results[0]->X_TS.translation().x) {
        ++violations;
        break;
      }
    }
  }
  std::printf("checks %ld violations %ld revisions %zu\n", checks, violations, revisions.size());
  return 0;
}
