#include "store/sqlite_log_images.h"

#include <zlib.h>

#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "store/frame_record_codec.h"

namespace frametree::store {
namespace {

// The log's blob format; its frame images are records of layout 2.
constexpr uint8_t kImageFormat = 2;
static_assert(kFrameRecordLayout == 2, "a new record layout needs a new log blob format");

constexpr uint8_t kTombstone = 0;
constexpr uint8_t kFrameImage = 1;

// The checksum of a log row: revision, commit time, then the blob's bytes before the checksum.
uint32_t LogChecksum(int64_t revision, int64_t commit_time_ns, absl::string_view bytes) {
  unsigned char head[16];
  for (int i = 0; i < 8; ++i) {
    head[i] = static_cast<unsigned char>((static_cast<uint64_t>(revision) >> (8 * i)) & 0xff);
    head[8 + i] =
        static_cast<unsigned char>((static_cast<uint64_t>(commit_time_ns) >> (8 * i)) & 0xff);
  }
  uLong crc = crc32(0L, Z_NULL, 0);
  crc = crc32(crc, head, sizeof(head));
  // zlib takes a uInt length: a blob is far below 4 GiB (SQLite's own limit is 1 GB).
  crc = crc32(crc, reinterpret_cast<const Bytef*>(bytes.data()), static_cast<uInt>(bytes.size()));
  return static_cast<uint32_t>(crc);
}

absl::Status Truncated(absl::string_view what, const ByteReader& in) {
  return absl::DataLossError(
      absl::StrCat("truncated in ", what, " (", in.size(), " bytes in all)"));
}

absl::StatusOr<LogImage> ReadImage(ByteReader& in, uint32_t index) {
  LogImage image;
  uint8_t tag = 0;
  const std::string what = absl::StrCat("image ", index);
  if (!in.U8(&tag)) return Truncated(what, in);
  if (!DecodeStr32(in, &image.name)) return Truncated(absl::StrCat(what, "'s name"), in);
  if (tag == kTombstone) return image;
  if (tag != kFrameImage) {
    return absl::DataLossError(absl::StrCat(what, " ('", image.name, "') has unknown tag ", tag));
  }
  absl::StatusOr<FrameRecord> r = DecodeFrameRecord(
      in, kFrameRecordLayout, image.name, absl::StrCat(what, " (frame '", image.name, "')"));
  if (!r.ok()) return r.status();
  image.frame = *std::move(r);
  return image;
}

}  // namespace

LogImagesWriter::LogImagesWriter(size_t frames) : out_(9 + frames * 160) {
  out_.U8(kImageFormat);
  out_.U32(0);  // the count, set by Finish
}

void LogImagesWriter::Tombstone(absl::string_view name) {
  ++count_;
  out_.U8(kTombstone);
  EncodeStr32(name, out_);
}

void LogImagesWriter::Frame(const FrameRecord& record, const std::optional<Sample>& newest) {
  ++count_;
  out_.U8(kFrameImage);
  EncodeStr32(record.name, out_);
  EncodeFrameRecord(record, newest, out_);
}

std::string LogImagesWriter::Finish(int64_t revision, int64_t commit_time_ns) {
  out_.SetU32(1, count_);
  out_.U32(LogChecksum(revision, commit_time_ns, out_.bytes()));
  return out_.Take();
}

absl::StatusOr<std::vector<LogImage>> ReadLogImages(absl::string_view blob, int64_t revision,
                                                    int64_t commit_time_ns) {
  ByteReader head(blob);
  uint8_t format = 0;
  if (!head.U8(&format)) return Truncated("the format byte", head);
  if (format != kImageFormat) {
    return absl::DataLossError(absl::StrCat("unknown image format ", format,
                                            " (this server reads format ", kImageFormat, ")"));
  }
  // format, count, checksum
  if (blob.size() < 9) return Truncated("the image count or the checksum", head);
  const absl::string_view body = blob.substr(0, blob.size() - 4);
  {
    ByteReader tail(blob.substr(body.size()));
    uint32_t stored = 0;
    tail.U32(&stored);
    const uint32_t computed = LogChecksum(revision, commit_time_ns, body);
    if (stored != computed) {
      return absl::DataLossError(absl::StrFormat(
          "checksum mismatch (stored %08x, computed %08x over the row's revision, commit time "
          "and %d bytes of images): the row is damaged",
          stored, computed, body.size()));
    }
  }
  ByteReader in(body);
  uint8_t skip = 0;
  uint32_t count = 0;
  in.U8(&skip);
  if (!in.U32(&count)) return Truncated("the image count", in);
  // Every image takes at least 5 bytes: a count beyond that is not believed.
  if (count > body.size() / 5) {
    return absl::DataLossError(
        absl::StrCat("the image count ", count, " exceeds what ", body.size(), " bytes can hold"));
  }
  std::vector<LogImage> images;
  images.reserve(count);
  for (uint32_t i = 0; i < count; ++i) {
    absl::StatusOr<LogImage> image = ReadImage(in, i);
    if (!image.ok()) return image.status();
    images.push_back(*std::move(image));
  }
  if (in.remaining() != 0) {
    return absl::DataLossError(
        absl::StrCat(in.remaining(), " bytes after the last of ", count, " images"));
  }
  return images;
}

}  // namespace frametree::store
