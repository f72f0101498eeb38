// The blob of one row of the SQLite store's write-behind log: the after-image of every frame
// the row's group touched.
//
//   blob   := u8 format (2) · u32 count · image{count} · u32 checksum
//   image  := u8 tag (0: tombstone, 1: frame) · str name · [frame record, layout 2]
// (str and the record: frame_record_codec.h.) The checksum is zlib's CRC-32 of the row's
// revision and commit time (i64 each) followed by every byte of the blob before it: a damaged
// blob, or a blob under another row's revision, is DATA_LOSS.
#ifndef FRAMETREE_STORE_SQLITE_LOG_IMAGES_H_
#define FRAMETREE_STORE_SQLITE_LOG_IMAGES_H_

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "frametree/core/frame_tree.h"
#include "store/byte_io.h"

namespace frametree::store {

class LogImagesWriter {
 public:
  // `frames`: how many images will be written (to size the buffer once).
  explicit LogImagesWriter(size_t frames);
  void Tombstone(absl::string_view name);
  void Frame(const FrameRecord& record, const std::optional<Sample>& newest);
  // The blob, with its count and the checksum for the row of `revision` and `commit_time_ns`.
  std::string Finish(int64_t revision, int64_t commit_time_ns);

 private:
  ByteWriter out_;
  uint32_t count_ = 0;
};

// One decoded image: a frame's state (with its newest sample, if any) or a tombstone.
struct LogImage {
  std::string name;
  std::optional<FrameRecord> frame;  // none: deleted or expired
};

// Reads a blob of the row of `revision` and `commit_time_ns`: checks the format byte and the
// checksum, then decodes every image. DATA_LOSS saying what was wrong and where.
absl::StatusOr<std::vector<LogImage>> ReadLogImages(absl::string_view blob, int64_t revision,
                                                    int64_t commit_time_ns);

}  // namespace frametree::store

#endif  // FRAMETREE_STORE_SQLITE_LOG_IMAGES_H_
