#include "wire/error_detail.h"

#include <algorithm>
#include <utility>

#include "absl/strings/cord.h"
#include "absl/strings/str_cat.h"
#include "frametree/core/frame_name.h"

namespace frametree::wire {

absl::Status WithDetail(absl::Status status, const v1::ErrorDetail& detail) {
  if (status.ok()) return status;
  v1::ErrorDetail merged = detail;
  if (std::optional<v1::ErrorDetail> existing = PayloadDetail(status)) merged.MergeFrom(*existing);
  status.SetPayload(kErrorDetailTypeUrl, absl::Cord(merged.SerializeAsString()));
  return status;
}

absl::Status InvalidField(absl::string_view field, absl::string_view frame,
                          absl::string_view reason) {
  v1::ErrorDetail detail;
  detail.set_field(std::string(field));
  detail.set_frame(std::string(frame));
  std::string message = frame.empty() ? absl::StrCat(field, ": ", reason)
                                      : absl::StrCat("frame '", frame, "': ", field, ": ", reason);
  return WithDetail(absl::InvalidArgumentError(message), detail);
}

absl::Status FrameError(const absl::Status& status, absl::string_view frame,
                        absl::string_view field) {
  v1::ErrorDetail detail;
  detail.set_frame(std::string(frame));
  detail.set_field(std::string(field));
  return WithDetail(status, detail);
}

absl::Status TooManyEntries(absl::string_view field, int count, int limit) {
  v1::ErrorDetail detail;
  detail.set_field(std::string(field));
  return WithDetail(absl::ResourceExhaustedError(absl::StrCat(
                        field, ": ", count, " entries, more than the server's limit of ", limit)),
                    detail);
}

absl::Status CheckFrameName(absl::string_view name, absl::string_view field) {
  absl::Status s = ValidateFrameName(name, field);
  if (s.ok()) return s;
  v1::ErrorDetail detail;
  detail.set_field(std::string(field));
  // An invalid name may be longer than a name can be, or not even text: cut on a code point.
  detail.set_frame(ValidUtf8(name, kMaxFrameNameBytes));
  return WithDetail(std::move(s), detail);
}

absl::Status CheckRevision(int64_t revision, absl::string_view field) {
  if (revision < 0) {
    return InvalidField(field, "", absl::StrCat("must be >= 0 (0 = the newest), got ", revision));
  }
  return absl::OkStatus();
}

namespace {

// The length of the well-formed UTF-8 sequence at the start of `s` (RFC 3629: no overlong
// forms, no surrogates, at most U+10FFFF), or 0 if there is none.
size_t SequenceLength(absl::string_view s) {
  const auto byte = [&s](size_t i) { return static_cast<unsigned char>(s[i]); };
  const unsigned char b0 = byte(0);
  if (b0 < 0x80) return 1;
  size_t n = 0;
  unsigned char lo = 0x80, hi = 0xBF;  // the allowed range of the second byte
  if (b0 >= 0xC2 && b0 <= 0xDF) {
    n = 2;
  } else if (b0 >= 0xE0 && b0 <= 0xEF) {
    n = 3;
    if (b0 == 0xE0) lo = 0xA0;
    if (b0 == 0xED) hi = 0x9F;
  } else if (b0 >= 0xF0 && b0 <= 0xF4) {
    n = 4;
    if (b0 == 0xF0) lo = 0x90;
    if (b0 == 0xF4) hi = 0x8F;
  } else {
    return 0;
  }
  if (s.size() < n || byte(1) < lo || byte(1) > hi) return 0;
  for (size_t i = 2; i < n; ++i) {
    if (byte(i) < 0x80 || byte(i) > 0xBF) return 0;
  }
  return n;
}

}  // namespace

std::string ValidUtf8(absl::string_view text, size_t max_bytes) {
  static constexpr absl::string_view kReplacement = "\xEF\xBF\xBD";  // U+FFFD
  std::string out;
  out.reserve(std::min(text.size(), max_bytes));
  while (!text.empty()) {
    const size_t n = SequenceLength(text);
    const absl::string_view piece = n == 0 ? kReplacement : text.substr(0, n);
    if (out.size() + piece.size() > max_bytes) break;
    out.append(piece.data(), piece.size());
    text.remove_prefix(n == 0 ? 1 : n);
  }
  return out;
}

std::optional<v1::ErrorDetail> PayloadDetail(const absl::Status& status) {
  auto payload = status.GetPayload(kErrorDetailTypeUrl);
  if (!payload) return std::nullopt;
  v1::ErrorDetail detail;
  if (!detail.ParseFromString(std::string(*payload))) return std::nullopt;
  return detail;
}

v1::ErrorDetail DetailOf(const absl::Status& status) {
  v1::ErrorDetail detail = PayloadDetail(status).value_or(v1::ErrorDetail());
  detail.set_code(static_cast<int>(status.code()));
  detail.set_message(ValidUtf8(status.message()));
  detail.set_frame(ValidUtf8(detail.frame(), kMaxFrameNameBytes));
  detail.set_edge(ValidUtf8(detail.edge(), kMaxFrameNameBytes));
  detail.set_field(ValidUtf8(detail.field(), 1024));
  return detail;
}

absl::Status StatusOf(const v1::ErrorDetail& detail) {
  absl::Status status(static_cast<absl::StatusCode>(detail.code()), detail.message());
  status.SetPayload(kErrorDetailTypeUrl, absl::Cord(detail.SerializeAsString()));
  return status;
}

}  // namespace frametree::wire
