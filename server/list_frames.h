// ListFrames in pages: a listing (server/listing.h) of the frames under a root (every frame: no
// root) in one snapshot, parents first, as far as the caller may read them, sent at most
// page_size frames and kMaxPageBytes a reply; next_page_token (server/page_token.h) continues
// it on the same snapshot.
#ifndef FRAMETREE_SERVER_LIST_FRAMES_H_
#define FRAMETREE_SERVER_LIST_FRAMES_H_

#include <memory>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "frametree/core/frame_tree.h"
#include "frametree/v1/frametree.pb.h"
#include "server/auth.h"
#include "server/listing.h"
#include "server/page_token.h"

namespace frametree::server {

inline constexpr int kDefaultPageSize = 1'000;
inline constexpr int kMaxPageSize = 10'000;

// The request's root must be a valid frame name when given, page_size >= 0.
absl::Status CheckListFrames(const v1::ListFramesRequest& request);

// The first page of a listing (a request without page_token) of `snapshot`; a root the caller
// may not read answers alike whether it exists or not. A listing longer than one page is kept
// in `cache` for the next pages.
absl::Status ListFirstPage(ListingCache& cache, absl::Time now,
                           std::shared_ptr<const Snapshot> snapshot, const Caller& caller,
                           const v1::ListFramesRequest& request, v1::ListFramesResponse* response);

// The request's page_token, read and checked against the request and the caller:
// INVALID_ARGUMENT (field page_token) if malformed or made for another listing.
absl::StatusOr<PageToken> ReadPageToken(const Caller& caller, const v1::ListFramesRequest& request);
// INVALID_ARGUMENT (field page_token): the listing of `token` is no longer held and its
// revision is no longer retained in `tree`.
absl::Status ExpiredPageToken(const PageToken& token, const FrameTree& tree);

// A later page of `listing` (of the token's revision and the request's root).
absl::Status ListNextPage(const Listing& listing, const PageToken& token, const Caller& caller,
                          const v1::ListFramesRequest& request, v1::ListFramesResponse* response);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_LIST_FRAMES_H_
