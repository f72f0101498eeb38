#include "store/write_job.h"

#include <set>
#include <string_view>
#include <utility>
#include <variant>

#include "absl/strings/str_cat.h"

namespace frametree::store {
namespace {

absl::Status CheckFrameLimit(const WriteBatch& batch, const Snapshot& base, int max_frames) {
  std::set<std::string_view> created;
  for (const FrameOp& op : batch.ops) {
    if (const auto* put = std::get_if<PutFrame>(&op); put != nullptr && !base.Contains(put->name)) {
      created.insert(put->name);
    }
  }
  const int64_t total = base.frame_count() + static_cast<int64_t>(created.size());
  if (total > max_frames) {
    return absl::ResourceExhaustedError(absl::StrCat("the batch would bring the tree to ", total,
                                                     " frames, more than the server's limit of ",
                                                     max_frames, " (--max_frames)"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::shared_ptr<const ChangeEvent>> StageWrite(FrameTree& tree, WriteBatch batch,
                                                              const WriteCheck& check,
                                                              int max_frames, ErrorDetail* detail) {
  std::shared_ptr<const Snapshot> base = tree.staged_snapshot();
  if (check) {
    if (absl::Status s = check(*base, batch); !s.ok()) return s;
  }
  if (absl::Status s = CheckFrameLimit(batch, *base, max_frames); !s.ok()) return s;
  return tree.Stage(std::move(batch), detail);
}

}  // namespace frametree::store
