// ListFrames' page tokens: what the next page of a listing needs, opaque to the client (the
// URL-safe base64 of a small fixed-layout struct with a checksum). A token binds the listing's
// request (root, at_revision, caller), the revision its first page read and where the next page
// starts; it holds no frame name, so a token says nothing about frames its caller may not read.
// The checksum catches a token that was cut, edited by mistake or made for another listing; it
// is not a signature. A token made by hand can name only what a caller could ask for anyway (a
// revision, a position in a listing): every frame of every page is still checked against the
// caller's prefixes, an unretained revision is an expired token, and its total_size is echoed
// back to that caller alone.
#ifndef FRAMETREE_SERVER_PAGE_TOKEN_H_
#define FRAMETREE_SERVER_PAGE_TOKEN_H_

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace frametree::server {

struct PageToken {
  int64_t revision = 0;  // of the listing's snapshot (the first page's reply)
  int64_t position = 0;  // index in the listing's order where the next page starts
  int64_t total_size = 0;
  uint64_t request = 0;  // RequestFingerprint of the call that started the listing
};

// What a token is bound to: the request's root and at_revision and the caller's name.
uint64_t RequestFingerprint(absl::string_view root, int64_t at_revision, absl::string_view caller);

std::string EncodePageToken(const PageToken& token);
// INVALID_ARGUMENT (field page_token) if `text` is not a well-formed token (its layout, version
// or checksum).
absl::StatusOr<PageToken> DecodePageToken(absl::string_view text);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_PAGE_TOKEN_H_
