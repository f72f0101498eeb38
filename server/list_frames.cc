#include "server/list_frames.h"

#include <algorithm>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "google/protobuf/io/coded_stream.h"
#include "server/errors.h"
#include "wire/frame_record.h"

namespace frametree::server {
namespace {

// A reply's fields other than its frames: revision, total_size (varints) and next_page_token
// (about 60 bytes), with room to spare.
constexpr size_t kReplyOverhead = 128;

int PageSizeOf(const v1::ListFramesRequest& request) {
  return request.page_size() == 0 ? kDefaultPageSize : std::min(request.page_size(), kMaxPageSize);
}

uint64_t FingerprintOf(const Caller& caller, const v1::ListFramesRequest& request) {
  return RequestFingerprint(request.root(), request.at_revision(), caller.name());
}

// Fills `response` with the page of `listing` that starts at `from`.
void FillPage(const Listing& listing, size_t from, int64_t total_size, const Caller& caller,
              const v1::ListFramesRequest& request, v1::ListFramesResponse* response) {
  size_t bytes = kReplyOverhead;
  const size_t next =
      WalkListing(listing, caller, from, PageSizeOf(request), [&](const FrameRecord& record) {
        v1::Frame frame;
        wire::ToProto(record, &frame);
        const size_t size = frame.ByteSizeLong();
        const size_t field = 1 + google::protobuf::io::CodedOutputStream::VarintSize64(size) + size;
        // Always one frame a page, so that a listing ends (a frame is far smaller anyway).
        if (response->frames_size() > 0 && bytes + field > kMaxPageBytes) return false;
        bytes += field;
        *response->add_frames() = std::move(frame);
        return true;
      });
  response->set_revision(listing.snapshot->revision());
  response->set_total_size(total_size);
  if (next < listing.order.size()) {
    PageToken token;
    token.revision = listing.snapshot->revision();
    token.position = static_cast<int64_t>(next);
    token.total_size = total_size;
    token.request = FingerprintOf(caller, request);
    response->set_next_page_token(EncodePageToken(token));
  }
}

}  // namespace

absl::Status CheckListFrames(const v1::ListFramesRequest& request) {
  if (request.page_size() < 0) {
    return InvalidField("page_size", "",
                        absl::StrCat("must be >= 0 (0 = the default, ", kDefaultPageSize,
                                     "; at most ", kMaxPageSize, " are sent)"));
  }
  if (request.root().empty()) return absl::OkStatus();
  return CheckFrameName(request.root(), "root");
}

absl::Status ListFirstPage(ListingCache& cache, absl::Time now,
                           std::shared_ptr<const Snapshot> snapshot, const Caller& caller,
                           const v1::ListFramesRequest& request, v1::ListFramesResponse* response) {
  std::shared_ptr<const Listing> listing = cache.Find(snapshot->revision(), request.root(), now);
  if (listing == nullptr) {
    absl::StatusOr<std::shared_ptr<const Listing>> made = MakeListing(snapshot, request.root());
    if (!made.ok()) {
      if (made.status().code() != absl::StatusCode::kNotFound || caller.MayRead(request.root())) {
        return FrameError(made.status(), request.root(), "root");
      }
      response->set_revision(snapshot->revision());  // as for a root without readable frames
      return absl::OkStatus();
    }
    listing = *std::move(made);
  }
  FillPage(*listing, 0, ReadableCount(*listing, caller), caller, request, response);
  if (!response->next_page_token().empty()) cache.Put(std::move(listing), now);
  return absl::OkStatus();
}

absl::StatusOr<PageToken> ReadPageToken(const Caller& caller,
                                        const v1::ListFramesRequest& request) {
  absl::StatusOr<PageToken> token = DecodePageToken(request.page_token());
  if (!token.ok()) return token.status();
  if (token->request != FingerprintOf(caller, request)) {
    return InvalidField("page_token", "",
                        "belongs to another listing: a next page must be asked with the root "
                        "and at_revision of the call that started the listing, by the same "
                        "caller");
  }
  return token;
}

absl::Status ExpiredPageToken(const PageToken& token, const FrameTree& tree) {
  const int64_t oldest_retained = tree.oldest_retained_revision();
  v1::ErrorDetail detail;
  detail.set_field("page_token");
  detail.set_revision(tree.revision());
  return WithDetail(
      absl::InvalidArgumentError(absl::StrCat(
          "page_token: has expired: the listing of revision ", token.revision,
          " was not continued for a while and that revision is no longer retained (the oldest "
          "is ",
          oldest_retained, "); list again from the first page")),
      detail);
}

absl::Status ListNextPage(const Listing& listing, const PageToken& token, const Caller& caller,
                          const v1::ListFramesRequest& request, v1::ListFramesResponse* response) {
  if (token.position > static_cast<int64_t>(listing.order.size())) {
    return InvalidField("page_token", "", "is not a page token of this server");
  }
  FillPage(listing, static_cast<size_t>(token.position), token.total_size, caller, request,
           response);
  return absl::OkStatus();
}

}  // namespace frametree::server
