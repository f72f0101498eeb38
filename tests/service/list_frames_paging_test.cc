// ListFrames in pages over a TCP channel with gRPC's default limits (4 MiB a message): every
// page from the first page's revision, parents before children across pages, the page size and
// byte bounds, and the page token's errors (malformed, another listing's, expired).
#include <grpcpp/grpcpp.h>

#include <map>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "server/page_token.h"
#include "service_test_util.h"

namespace frametree::testing {
namespace {

using grpc::StatusCode;

class ListFramesPagingTest : public TcpServiceFixture {
 protected:
  grpc::Status List(const v1::ListFramesRequest& request, v1::ListFramesResponse* response) {
    grpc::ClientContext context;
    return tcp_->ListFrames(&context, request, response);
  }

  // Every page of the listing of `request`, in order.
  std::vector<v1::ListFramesResponse> AllPages(v1::ListFramesRequest request) {
    std::vector<v1::ListFramesResponse> pages;
    request.clear_page_token();
    do {
      v1::ListFramesResponse page;
      const grpc::Status status = List(request, &page);
      EXPECT_TRUE(status.ok()) << status.error_message();
      if (!status.ok()) break;
      request.set_page_token(page.next_page_token());
      pages.push_back(std::move(page));
    } while (!request.page_token().empty());
    return pages;
  }

  // The pages' frames (name -> frame), checking that a frame's parent came before it.
  static std::map<std::string, v1::Frame> Frames(const std::vector<v1::ListFramesResponse>& pages) {
    std::map<std::string, v1::Frame> seen;
    for (const v1::ListFramesResponse& page : pages) {
      for (const v1::Frame& frame : page.frames()) {
        EXPECT_TRUE(frame.parent().empty() || seen.contains(frame.parent()))
            << frame.name() << " before its parent " << frame.parent();
        EXPECT_TRUE(seen.emplace(frame.name(), frame).second) << frame.name() << " twice";
      }
    }
    return seen;
  }

  static void ExpectTokenError(const grpc::Status& status, const std::string& reason) {
    EXPECT_GRPC_ERROR(status, StatusCode::INVALID_ARGUMENT, reason);
    EXPECT_NE(status.error_message().find("page_token"), std::string::npos);
    EXPECT_EQ(DetailOf(status).field(), "page_token");
  }
};

// 25 groups of 99 leaves: 2,501 frames in pages of the default 1,000, each of the first
// page's revision, with the whole listing's size, parents first across pages.
TEST_F(ListFramesPagingTest, PagesOfTheDefaultSizeGiveTheWholeTreeParentsFirst) {
  const int64_t revision = PutTree(25, 99);
  const std::vector<v1::ListFramesResponse> pages = AllPages({});
  ASSERT_EQ(pages.size(), 3u);
  EXPECT_EQ(pages[0].frames_size(), 1'000);
  EXPECT_EQ(pages[1].frames_size(), 1'000);
  EXPECT_EQ(pages[2].frames_size(), 501);
  for (const v1::ListFramesResponse& page : pages) {
    EXPECT_EQ(page.revision(), revision);
    EXPECT_EQ(page.total_size(), 2'501);
  }
  EXPECT_FALSE(pages[0].next_page_token().empty());
  EXPECT_TRUE(pages[2].next_page_token().empty());
  EXPECT_EQ(Frames(pages).size(), 2'501u);
  // A tree of one page has no token.
  v1::ListFramesRequest small;
  small.set_root("g3");
  const std::vector<v1::ListFramesResponse> one = AllPages(small);
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0].frames_size(), 100);
  EXPECT_EQ(one[0].total_size(), 100);
}

// Writes between pages (a pose changed, frames deleted and added, a frame moved) do not tear
// the listing: its pages give exactly the tree of the first page's revision.
TEST_F(ListFramesPagingTest, WritesBetweenPagesDoNotTearTheListing) {
  const int64_t revision = PutTree(25, 99);
  v1::ListFramesRequest request;
  request.set_page_size(700);
  v1::ListFramesResponse first;
  ASSERT_GRPC_OK(List(request, &first));
  EXPECT_EQ(first.revision(), revision);
  // The last frames in parents-first order are leaves of the last groups: change them.
  ASSERT_EQ(Put(Static("g24/l98", "g24", Translation(0, 0, 42))), revision + 1);
  v1::DeleteFramesRequest del;
  del.add_names("g23");
  del.set_recursive(true);
  v1::DeleteFramesResponse deleted;
  {
    grpc::ClientContext context;
    ASSERT_GRPC_OK(tcp_->DeleteFrames(&context, del, &deleted));
  }
  ASSERT_GT(Put(Static("late", "world", Translation(1, 1, 1))), 0);
  ASSERT_GT(Put(Static("g22/l5", "g21", Translation(0, 5, 0))), 0);  // moved

  std::vector<v1::ListFramesResponse> pages = {first};
  request.set_page_token(first.next_page_token());
  while (!request.page_token().empty()) {
    v1::ListFramesResponse page;
    ASSERT_GRPC_OK(List(request, &page));
    EXPECT_EQ(page.revision(), revision);
    request.set_page_token(page.next_page_token());
    pages.push_back(std::move(page));
  }
  EXPECT_EQ(pages.size(), 4u);
  const std::map<std::string, v1::Frame> frames = Frames(pages);
  EXPECT_EQ(frames.size(), 2'501u);
  EXPECT_FALSE(frames.contains("late"));
  ASSERT_TRUE(frames.contains("g23/l7"));
  ASSERT_TRUE(frames.contains("g24/l98"));
  EXPECT_EQ(frames.at("g24/l98").pose().translation().z(), 0);
  EXPECT_EQ(frames.at("g24/l98").pose().translation().y(), 98);
  EXPECT_EQ(frames.at("g22/l5").parent(), "g22");
  // The same as a listing of that revision read in one go.
  v1::ListFramesRequest at;
  at.set_at_revision(revision);
  at.set_page_size(10'000);
  const std::vector<v1::ListFramesResponse> whole = AllPages(at);
  ASSERT_EQ(whole.size(), 1u);
  const std::map<std::string, v1::Frame> expected = Frames(whole);
  ASSERT_EQ(expected.size(), frames.size());
  for (const auto& [name, frame] : expected) {
    EXPECT_EQ(frames.at(name).SerializeAsString(), frame.SerializeAsString()) << name;
  }
  // A new listing reads the newest revision.
  v1::ListFramesResponse now;
  ASSERT_GRPC_OK(List({}, &now));
  EXPECT_EQ(now.revision(), revision + 4);
  EXPECT_EQ(now.total_size(), 2'501 - 100 + 1);
}

TEST_F(ListFramesPagingTest, PageSizeBounds) {
  PutTree(110, 99);  // 11,001 frames
  v1::ListFramesRequest request;
  request.set_page_size(-1);
  v1::ListFramesResponse response;
  const grpc::Status negative = List(request, &response);
  EXPECT_GRPC_ERROR(negative, StatusCode::INVALID_ARGUMENT, "page_size: must be >= 0");
  EXPECT_EQ(DetailOf(negative).field(), "page_size");

  request.set_page_size(7);
  ASSERT_GRPC_OK(List(request, &response));
  EXPECT_EQ(response.frames_size(), 7);
  EXPECT_EQ(response.total_size(), 11'001);
  // A page size may change from one page to the next.
  request.set_page_token(response.next_page_token());
  request.set_page_size(3);
  v1::ListFramesResponse second;
  ASSERT_GRPC_OK(List(request, &second));
  ASSERT_EQ(second.frames_size(), 3);
  EXPECT_NE(second.frames(0).name(), response.frames(6).name());

  request.clear_page_token();
  request.set_page_size(1'000'000);  // read as 10,000
  const std::vector<v1::ListFramesResponse> pages = AllPages(request);
  ASSERT_EQ(pages.size(), 2u);
  EXPECT_EQ(pages[0].frames_size(), 10'000);
  EXPECT_EQ(pages[1].frames_size(), 1'001);
}

// ~30,000 frames with long names (~6 MiB in all): no reply passes 2 MiB (pages of 10,000 asked
// end early), and each arrives through a channel with the default 4 MiB limit.
TEST_F(ListFramesPagingTest, EveryReplyStaysUnderTwoMebibytes) {
  const std::string pad(180, 'x');
  PutTree(300, 99, pad);
  v1::ListFramesRequest request;
  request.set_page_size(10'000);
  const std::vector<v1::ListFramesResponse> pages = AllPages(request);
  size_t frames = 0;
  for (const v1::ListFramesResponse& page : pages) {
    EXPECT_LE(page.ByteSizeLong(), size_t{2} << 20);
    EXPECT_LT(page.frames_size(), 10'000);
    frames += page.frames_size();
  }
  EXPECT_GE(pages.size(), 4u);
  EXPECT_EQ(frames, 30'001u);
  EXPECT_EQ(Frames(pages).size(), 30'001u);
}

TEST_F(ListFramesPagingTest, MalformedTokensAreInvalidArgument) {
  PutTree(25, 99);
  v1::ListFramesResponse first;
  ASSERT_GRPC_OK(List({}, &first));
  const std::string token = first.next_page_token();
  ASSERT_FALSE(token.empty());
  std::string flipped = token;
  flipped[10] = flipped[10] == 'A' ? 'B' : 'A';
  for (const std::string& bad : {std::string("not a token"), token.substr(0, token.size() - 4),
                                 flipped, token + "AAAA", std::string(1000, 'A')}) {
    v1::ListFramesRequest request;
    request.set_page_token(bad);
    v1::ListFramesResponse response;
    ExpectTokenError(List(request, &response), "is not a page token");
  }
}

// A well-formed token of this listing naming a revision the server never reached (made by
// hand, or kept across a restart of a memory store) is not one of this server's, and never an
// at_revision error: the request gave no at_revision.
TEST_F(ListFramesPagingTest, ATokenOfARevisionNotReachedIsInvalidArgument) {
  const int64_t revision = PutTree(25, 99);
  v1::ListFramesResponse first;
  ASSERT_GRPC_OK(List({}, &first));
  absl::StatusOr<server::PageToken> token = server::DecodePageToken(first.next_page_token());
  ASSERT_TRUE(token.ok()) << token.status();
  ASSERT_EQ(token->revision, revision);
  token->revision = revision + 100;
  v1::ListFramesRequest request;
  request.set_page_token(server::EncodePageToken(*token));
  v1::ListFramesResponse response;
  ExpectTokenError(List(request, &response), "is not a page token of this server");
}

TEST_F(ListFramesPagingTest, AnotherListingsTokenIsInvalidArgument) {
  const int64_t revision = PutTree(25, 99);
  v1::ListFramesResponse first;
  ASSERT_GRPC_OK(List({}, &first));
  v1::ListFramesRequest other_root;
  other_root.set_root("g1");
  other_root.set_page_token(first.next_page_token());
  v1::ListFramesResponse response;
  ExpectTokenError(List(other_root, &response), "belongs to another listing");
  v1::ListFramesRequest other_revision;
  other_revision.set_at_revision(revision);
  other_revision.set_page_token(first.next_page_token());
  ExpectTokenError(List(other_revision, &response), "belongs to another listing");
  // The right request continues it.
  v1::ListFramesRequest right;
  right.set_page_token(first.next_page_token());
  ASSERT_GRPC_OK(List(right, &response));
  EXPECT_EQ(response.frames_size(), 1'000);
}

// A listing let go by the server (idle for 60 s, or pushed out by newer ones) goes on from its
// revision while that is retained; once the revision is gone too, its token has expired.
TEST_F(ListFramesPagingTest, ListingsLetGoAreMadeAgainOrExpire) {
  server::ServerOptions options;
  options.tree.retained_revisions = 4;
  StartTcp(options);
  const int64_t revision = PutTree(40, 99);  // 4,001 frames
  v1::ListFramesResponse first;
  ASSERT_GRPC_OK(List({}, &first));
  // Idle for longer than 60 s (the server's clock is the test's).
  now_ns_ += 61'000'000'000;
  v1::ListFramesRequest request;
  request.set_page_token(first.next_page_token());
  v1::ListFramesResponse second;
  ASSERT_GRPC_OK(List(request, &second));  // made again from the retained revision
  EXPECT_EQ(second.revision(), revision);
  EXPECT_EQ(second.frames_size(), 1'000);
  EXPECT_NE(second.frames(0).name(), first.frames(999).name());

  // Pushed out by 40 listings of other roots (each longer than its page, so each is kept).
  for (int g = 0; g < 40; ++g) {
    v1::ListFramesRequest other;
    other.set_root(absl::StrCat("g", g));
    other.set_page_size(10);
    v1::ListFramesResponse page;
    ASSERT_GRPC_OK(List(other, &page));
    ASSERT_FALSE(page.next_page_token().empty());
  }
  for (int i = 0; i < 5; ++i) ASSERT_GT(Put(Static("g0", "world", Translation(i, 9, 9))), 0);
  request.set_page_token(second.next_page_token());
  v1::ListFramesResponse third;
  const grpc::Status expired = List(request, &third);
  ExpectTokenError(expired, "has expired");
  EXPECT_NE(expired.error_message().find(absl::StrCat("revision ", revision)), std::string::npos)
      << expired.error_message();
}

// A listing being paged is kept although its revision leaves the retained window meanwhile.
TEST_F(ListFramesPagingTest, AListingBeingPagedOutlivesItsRevision) {
  server::ServerOptions options;
  options.tree.retained_revisions = 2;
  StartTcp(options);
  const int64_t revision = PutTree(30, 99);  // 3,001 frames
  v1::ListFramesResponse first;
  ASSERT_GRPC_OK(List({}, &first));
  for (int i = 0; i < 4; ++i) ASSERT_GT(Put(Static("g0", "world", Translation(i, 9, 9))), 0);
  v1::ListFramesRequest old;
  old.set_at_revision(revision);
  v1::ListFramesResponse gone;
  EXPECT_EQ(List(old, &gone).error_code(), StatusCode::OUT_OF_RANGE);
  std::vector<v1::ListFramesResponse> pages = {first};
  v1::ListFramesRequest request;
  request.set_page_token(first.next_page_token());
  while (!request.page_token().empty()) {
    v1::ListFramesResponse page;
    ASSERT_GRPC_OK(List(request, &page));
    EXPECT_EQ(page.revision(), revision);
    request.set_page_token(page.next_page_token());
    pages.push_back(std::move(page));
  }
  const std::map<std::string, v1::Frame> frames = Frames(pages);
  EXPECT_EQ(frames.size(), 3'001u);
  EXPECT_EQ(frames.at("g0").pose().translation().y(), 0);
}

}  // namespace
}  // namespace frametree::testing
