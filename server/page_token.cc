#include "server/page_token.h"

#include "absl/strings/escaping.h"
#include "server/errors.h"

namespace frametree::server {
namespace {

constexpr uint8_t kVersion = 1;
// version, revision, position, total_size, request, checksum.
constexpr size_t kBytes = 1 + 8 * 5;

// FNV-1a, 64 bits: the same on every server and every run, so a token stays readable by a
// restarted server or another replica that still retains its revision.
uint64_t Fnv1a(absl::string_view bytes, uint64_t hash = 14695981039346656037ull) {
  for (unsigned char c : bytes) {
    hash ^= c;
    hash *= 1099511628211ull;
  }
  return hash;
}

void Put64(uint64_t value, char* out) {
  for (int i = 0; i < 8; ++i) out[i] = static_cast<char>((value >> (8 * i)) & 0xff);
}
uint64_t Get64(const char* in) {
  uint64_t value = 0;
  for (int i = 0; i < 8; ++i) value |= uint64_t{static_cast<unsigned char>(in[i])} << (8 * i);
  return value;
}

absl::Status Malformed() {
  return InvalidField("page_token", "",
                      "is not a page token of this server (pass the next_page_token of the "
                      "previous ListFrames reply unchanged)");
}

}  // namespace

uint64_t RequestFingerprint(absl::string_view root, int64_t at_revision, absl::string_view caller) {
  char revision[8];
  Put64(static_cast<uint64_t>(at_revision), revision);
  uint64_t hash = Fnv1a(root);
  hash = Fnv1a(absl::string_view("\0", 1), hash);
  hash = Fnv1a(absl::string_view(revision, 8), hash);
  return Fnv1a(caller, hash);
}

std::string EncodePageToken(const PageToken& token) {
  char bytes[kBytes];
  bytes[0] = static_cast<char>(kVersion);
  Put64(static_cast<uint64_t>(token.revision), bytes + 1);
  Put64(static_cast<uint64_t>(token.position), bytes + 9);
  Put64(static_cast<uint64_t>(token.total_size), bytes + 17);
  Put64(token.request, bytes + 25);
  Put64(Fnv1a(absl::string_view(bytes, kBytes - 8)), bytes + 33);
  return absl::WebSafeBase64Escape(absl::string_view(bytes, kBytes));
}

absl::StatusOr<PageToken> DecodePageToken(absl::string_view text) {
  std::string bytes;
  if (text.size() > 2 * kBytes || !absl::WebSafeBase64Unescape(text, &bytes) ||
      bytes.size() != kBytes || static_cast<uint8_t>(bytes[0]) != kVersion ||
      Get64(bytes.data() + 33) != Fnv1a(absl::string_view(bytes.data(), kBytes - 8))) {
    return Malformed();
  }
  PageToken token;
  token.revision = static_cast<int64_t>(Get64(bytes.data() + 1));
  token.position = static_cast<int64_t>(Get64(bytes.data() + 9));
  token.total_size = static_cast<int64_t>(Get64(bytes.data() + 17));
  token.request = Get64(bytes.data() + 25);
  if (token.revision < 0 || token.position < 0 || token.total_size < 0) return Malformed();
  return token;
}

}  // namespace frametree::server
