// The values the etcd store keeps under its prefix (see etcd_store.h for the keys), each
// starting with a tag byte and a format version byte:
//   guard, a batch:  'B' · 1 · str write_id · i64 commit_time_ns · u8 source · str authority
//                    · str batch authority · i64 op count · op{count}
//   guard, a fence:  'F' · 1 · str write_id · i64 tree_revision · i64 commit_time_ns
//   frame record:    'R' · 2 · the frame's record, layout 2 (frame_record_codec.h); version 1
//                    (layout 1) is read too
// Here str := i64 byte length · bytes; integers and doubles as in byte_io.h.
#ifndef FRAMETREE_STORE_ETCD_VALUES_H_
#define FRAMETREE_STORE_ETCD_VALUES_H_

#include <cstdint>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "frametree/core/frame_tree.h"

namespace frametree::store {

std::string EncodeBatchValue(const ChangeEvent& event, const std::string& write_id);
// A fence records the tree revision (and its commit time) it was written on: it moves the
// guard without being a frametree revision.
std::string EncodeFenceValue(const std::string& write_id, int64_t tree_revision,
                             TimeNs commit_time_ns);
struct GuardValue {
  bool fence = false;
  std::string write_id;
  ChangeEvent event;                // revision unset (it is the key's mod_revision)
  int64_t fence_tree_revision = 0;  // fences only
  TimeNs fence_commit_time_ns = 0;  // fences only
};
absl::StatusOr<GuardValue> DecodeGuardValue(const std::string& bytes);

// The record's modified_revision is written too, but on reading the key's mod_revision stands
// for it (the writer encodes before etcd assigns the revision).
std::string EncodeFrameValue(const FrameRecord& record, const std::optional<Sample>& newest);
absl::StatusOr<FrameRecord> DecodeFrameValue(const std::string& name, const std::string& bytes);

}  // namespace frametree::store

#endif  // FRAMETREE_STORE_ETCD_VALUES_H_
