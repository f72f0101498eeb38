// The values the etcd store keeps under its prefix (see etcd_store.h for the keys), each
// starting with a tag byte and a format version byte:
//   guard, a batch:  'B' · 1 · str write_id · i64 commit_time_ns · u8 source · str authority
//                    · str batch authority · i64 op count · op{count}
//   guard, a fence:  'F' · 1 · str write_id · i64 tree_revision · i64 commit_time_ns
//   guard, a staged batch (one too big for one Txn, etcd_staging.h):
//                    'P' · 1 · str write_id · i64 commit_time_ns · u8 source · str authority
//                    · str batch authority · str batch id · i64 op chunks · i64 op count
//   frame record:    'R' · 2 · the frame's record, layout 2 (frame_record_codec.h); version 1
//                    (layout 1) is read too
//   folded record:   'W' · 1 · i64 modified_revision · a frame record value ('R' ...): a staged
//                    batch's record copied into its frame key after the commit, at a later etcd
//                    revision than the batch's own (which it keeps)
//   op chunk:        'O' · 1 · i64 op count · op{count}
//   record chunk:    'C' · 1 · i64 count · (str name · u8 present · str frame record value)
//                    {count}; present 0: the batch deleted the frame (empty value)
//   commit marker:   'M' · 1 · str batch id · i64 record chunks
// Here str := i64 byte length · bytes; integers and doubles as in byte_io.h.
#ifndef FRAMETREE_STORE_ETCD_VALUES_H_
#define FRAMETREE_STORE_ETCD_VALUES_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "frametree/core/frame_tree.h"

namespace frametree::store {

std::string EncodeBatchValue(const ChangeEvent& event, const std::string& write_id);
// A fence records the tree revision (and its commit time) it was written on: it moves the
// guard without being a frametree revision.
std::string EncodeFenceValue(const std::string& write_id, int64_t tree_revision,
                             TimeNs commit_time_ns);
// A staged batch's guard value: the event's fields as EncodeBatchValue writes them, but its ops
// in `op_chunks` op chunks of the batch `batch_id` (`op_count` ops in all).
std::string EncodePointerValue(const ChangeEvent& event, const std::string& write_id,
                               const std::string& batch_id, int64_t op_chunks, int64_t op_count);
struct GuardValue {
  bool fence = false;
  bool pointer = false;  // a staged batch: its ops are in the op chunks below
  std::string batch_id;  // pointers only
  int64_t op_chunks = 0;
  int64_t op_count = 0;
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
// A frame key's value as the loader reads it: a record value (its modified_revision is then
// `key_mod_revision`) or a folded one (its own).
std::string EncodeFoldedFrameValue(int64_t modified_revision, const std::string& record_value);
absl::StatusOr<FrameRecord> DecodeFrameKeyValue(const std::string& name, const std::string& bytes,
                                                int64_t key_mod_revision);

// A staged batch's chunks and its commit marker.
std::string EncodeOpChunk(const std::vector<FrameOp>& ops);
absl::Status DecodeOpChunk(const std::string& bytes, std::vector<FrameOp>* out);
// One changed frame of a staged batch: its record value after the batch, or nullopt (deleted).
struct StagedRecord {
  std::string name;
  std::optional<std::string> value;
};
std::string EncodeRecordChunk(const std::vector<StagedRecord>& records);
absl::Status DecodeRecordChunk(const std::string& bytes, std::vector<StagedRecord>* out);
struct CommitMarker {
  std::string batch_id;
  int64_t record_chunks = 0;
};
std::string EncodeCommitMarker(const CommitMarker& marker);
absl::StatusOr<CommitMarker> DecodeCommitMarker(const std::string& bytes);
// The bytes one op adds to an op chunk (for sizing chunks before encoding them).
size_t EncodedOpSize(const FrameOp& op);

}  // namespace frametree::store

#endif  // FRAMETREE_STORE_ETCD_VALUES_H_
