#include "server/stats.h"

#include <memory>
#include <string>
#include <vector>

#include "wire/time.h"

namespace frametree::server {

void FillStats(const FrameTree& tree, int watchers, absl::Time start_time,
               const MethodCounters& counters, v1::GetStatsResponse* response) {
  std::shared_ptr<const Snapshot> snapshot = tree.snapshot();
  response->set_revision(snapshot->revision());
  response->set_frames(snapshot->frame_count());
  int64_t samples = 0;
  if (absl::StatusOr<std::vector<FrameRecord>> frames = snapshot->ListFrames("", true);
      frames.ok()) {
    for (const FrameRecord& frame : *frames) samples += static_cast<int64_t>(frame.samples.size());
  }
  response->set_samples(samples);
  response->set_oldest_retained_revision(tree.oldest_retained_revision());
  response->set_retained_revisions(tree.retained_count());
  response->set_watchers(watchers);
  *response->mutable_start_time() = wire::ToTimestamp(absl::ToUnixNanos(start_time));
  for (int i = 0; i < static_cast<int>(Method::kCount); ++i) {
    v1::MethodStats* m = response->add_methods();
    m->set_method(std::string(MethodName(static_cast<Method>(i))));
    m->set_calls(counters.calls(static_cast<Method>(i)));
    m->set_errors(counters.errors(static_cast<Method>(i)));
  }
}

}  // namespace frametree::server
