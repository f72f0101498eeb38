// The one byte encoding of a stored frame: its FrameRecord (name aside, which the container
// holds) with at most its newest sample. The SQLite store's log rows and the etcd store's
// frame keys both hold it; each container names the layout it was written in.
//
// Layout 2 (written; byte_io.h's integers and doubles, str := u32 byte length · bytes):
//   str parent · u8 kind (0 static, 1 dynamic) · u8 flags (1: has ttl, 2: has sample)
//   · [i64 ttl_ns] · i64 window_ns · i32 max_samples · str authority · i64 modified_revision
//   · i64 last_arrival_ns · [i64 stamp_ns · f64 rw rx ry rz dw dx dy dz]
// Layout 1 (read only: etcd frame keys of format version 1; str := i64 byte length · bytes):
//   str parent · u8 kind · u8 has_ttl · [i64 ttl_ns] · i64 window_ns · i64 max_samples
//   · str authority · i64 last_arrival_ns · u8 has_sample · [i64 stamp_ns · f64 × 8]
//   (no modified_revision: it reads as 0).
#ifndef FRAMETREE_STORE_FRAME_RECORD_CODEC_H_
#define FRAMETREE_STORE_FRAME_RECORD_CODEC_H_

#include <cstdint>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "frametree/core/frame_tree.h"
#include "store/byte_io.h"

namespace frametree::store {

constexpr uint8_t kFrameRecordLayout = 2;

// Appends `record` (not its name, nor its samples) with `newest` as its one sample.
void EncodeFrameRecord(const FrameRecord& record, const std::optional<Sample>& newest,
                       ByteWriter& out);

// Reads one record of `layout` (1 or 2) named `name` and checks it (CheckStoredFrame).
// DATA_LOSS naming `of` ("image 3 (frame 'arm')") and what is wrong: truncated, an unknown
// kind or flag, a pose that is not a rigid transform.
absl::StatusOr<FrameRecord> DecodeFrameRecord(ByteReader& in, uint8_t layout, std::string name,
                                              absl::string_view of);

// What every stored frame satisfies, whichever store it comes from: no negative time-to-live
// or history limit (a damaged TTL would make the next sweep delete a subtree, durably), and a
// static frame has its pose. DATA_LOSS naming `of` otherwise.
absl::Status CheckStoredFrame(const FrameRecord& record, absl::string_view of);

// A string of layout 2 (u32 byte length · bytes).
inline void EncodeStr32(absl::string_view s, ByteWriter& out) {
  out.U32(static_cast<uint32_t>(s.size()));
  out.Bytes(s);
}
inline bool DecodeStr32(ByteReader& in, std::string* s) {
  uint32_t n = 0;
  return in.U32(&n) && in.Bytes(n, s);
}

}  // namespace frametree::store

#endif  // FRAMETREE_STORE_FRAME_RECORD_CODEC_H_
