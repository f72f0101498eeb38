// Service tests: a caller limited to frame prefixes learns nothing about frames it may not
// read (paths, listings, refusals), and a reload of the credentials ends the watch streams it
// no longer allows. Over a TCP channel to the real server.
#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "server/auth.h"
#include "service_test_util.h"

namespace frametree::testing {
namespace {

using grpc::StatusCode;

class PrefixAccessTest : public ServiceFixture {
 protected:
  void SetUp() override {
    auth_file_ = absl::StrCat(::testing::TempDir(), "/frametree-prefix-", getpid(), ".txt");
    WriteAuth(true);
    server::ServerOptions options;
    options.auth.file = auth_file_;
    StartServer(options);
    tcp_ = v1::FrameTree::NewStub(grpc::CreateChannel(absl::StrCat("127.0.0.1:", server_->port()),
                                                      grpc::InsecureChannelCredentials()));
    // world ─ hidden/base ─ robot1/base ─ robot1/arm ; world ─ robot1/cam
    v1::PutFramesRequest put;
    *put.add_operations() = Root("world");
    *put.add_operations() = Static("hidden/base", "world", Translation(1, 0, 0));
    *put.add_operations() = Static("robot1/base", "hidden/base", Translation(0, 1, 0));
    *put.add_operations() = Static("robot1/arm", "robot1/base", Translation(0, 0, 1));
    *put.add_operations() = Static("robot1/cam", "world", Translation(0, 0, 2));
    grpc::ClientContext context;
    Authorize(context, "tok-admin");
    v1::PutFramesResponse response;
    ASSERT_TRUE(tcp_->PutFrames(&context, put, &response).ok());
  }
  void TearDown() override {
    server_.reset();
    std::remove(auth_file_.c_str());
  }
  void WriteAuth(bool with_robot1) {
    std::ofstream out(auth_file_, std::ios::trunc);
    out << "sha256:" << server::Sha256Hex("tok-admin") << " admin admin\n";
    if (with_robot1) out << "sha256:" << server::Sha256Hex("tok-r1") << " robot1 write robot1/\n";
  }
  static void Authorize(grpc::ClientContext& context, const std::string& token) {
    context.AddMetadata("authorization", "Bearer " + token);
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
  }

  std::string auth_file_;
  std::unique_ptr<v1::FrameTree::Stub> tcp_;
};

// include_path leaves out the frames outside the caller's prefixes (before: hidden/base and
// world were shown).
TEST_F(PrefixAccessTest, IncludePathShowsOnlyReadableFrames) {
  v1::LookupRequest lookup;
  lookup.set_target_frame("robot1/cam");
  lookup.set_source_frame("robot1/arm");
  lookup.set_include_path(true);
  grpc::ClientContext context;
  Authorize(context, "tok-r1");
  v1::LookupResponse response;
  ASSERT_GRPC_OK(tcp_->Lookup(&context, lookup, &response));
  ASSERT_EQ(response.path_size(), 3) << response.DebugString();
  EXPECT_EQ(response.path(0), "robot1/arm");
  EXPECT_EQ(response.path(1), "robot1/base");
  EXPECT_EQ(response.path(2), "robot1/cam");
  // The admin sees the whole path.
  grpc::ClientContext admin;
  Authorize(admin, "tok-admin");
  ASSERT_GRPC_OK(tcp_->Lookup(&admin, lookup, &response));
  EXPECT_EQ(response.path_size(), 5);
  // LookupBatch and WatchTransform alike.
  v1::LookupBatchRequest batch;
  *batch.add_lookups() = lookup;
  grpc::ClientContext batch_context;
  Authorize(batch_context, "tok-r1");
  v1::LookupBatchResponse batch_response;
  ASSERT_GRPC_OK(tcp_->LookupBatch(&batch_context, batch, &batch_response));
  EXPECT_EQ(batch_response.results(0).response().path_size(), 3);
  grpc::ClientContext watch_context;
  Authorize(watch_context, "tok-r1");
  v1::WatchTransformRequest watch;
  *watch.mutable_lookup() = lookup;
  auto reader = tcp_->WatchTransform(&watch_context, watch);
  v1::WatchTransformEvent event;
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.value().path_size(), 3) << event.DebugString();
  watch_context.TryCancel();
  while (reader->Read(&event)) {
  }
  reader->Finish();
}

// A lookup's error names no frame of the path that the caller may not read: here the roots of
// two trees, 'world' and 'hidden/root' (before: both named in the message).
TEST_F(PrefixAccessTest, LookupErrorsDoNotNameUnreadableFramesOfThePath) {
  {
    v1::PutFramesRequest put;
    *put.add_operations() = Root("hidden/root");
    *put.add_operations() = Static("robot1/far", "hidden/root", Translation(1, 0, 0));
    grpc::ClientContext context;
    Authorize(context, "tok-admin");
    v1::PutFramesResponse response;
    ASSERT_GRPC_OK(tcp_->PutFrames(&context, put, &response));
  }
  v1::LookupRequest lookup;
  lookup.set_target_frame("robot1/arm");
  lookup.set_source_frame("robot1/far");
  auto check = [](const grpc::Status& status, const v1::ErrorDetail& detail, bool limited) {
    EXPECT_EQ(status.error_code(), StatusCode::FAILED_PRECONDITION) << status.error_message();
    for (const std::string hidden : {"'world'", "'hidden/root'"}) {
      EXPECT_EQ(status.error_message().find(hidden) == std::string::npos, limited)
          << status.error_message();
      EXPECT_EQ(detail.message().find(hidden) == std::string::npos, limited) << detail.message();
    }
    if (limited) {
      EXPECT_NE(detail.frame(), "world");
      EXPECT_NE(detail.frame(), "hidden/root");
      EXPECT_NE(detail.edge(), "world");
      EXPECT_NE(detail.edge(), "hidden/root");
    }
  };
  for (const auto& [token, limited] : {std::pair{"tok-r1", true}, std::pair{"tok-admin", false}}) {
    grpc::ClientContext context;
    Authorize(context, token);
    v1::LookupResponse response;
    const grpc::Status status = tcp_->Lookup(&context, lookup, &response);
    check(status, DetailOf(status), limited);
  }
  // LookupBatch's per-entry error alike.
  v1::LookupBatchRequest batch;
  *batch.add_lookups() = lookup;
  grpc::ClientContext context;
  Authorize(context, "tok-r1");
  v1::LookupBatchResponse response;
  ASSERT_GRPC_OK(tcp_->LookupBatch(&context, batch, &response));
  ASSERT_TRUE(response.results(0).has_error());
  const v1::ErrorDetail& error = response.results(0).error();
  EXPECT_EQ(error.message().find("'world'"), std::string::npos) << error.message();
  EXPECT_EQ(error.message().find("'hidden/root'"), std::string::npos) << error.message();
}

// ListFrames on a root outside the prefix answers alike whether the root exists or not
// (before: NOT_FOUND for a missing one, an empty list for an existing one).
TEST_F(PrefixAccessTest, ListFramesOutsideThePrefixDoesNotTellExistence) {
  auto list = [this](const std::string& root, v1::ListFramesResponse* response) {
    grpc::ClientContext context;
    Authorize(context, "tok-r1");
    v1::ListFramesRequest request;
    request.set_root(root);
    return tcp_->ListFrames(&context, request, response);
  };
  v1::ListFramesResponse existing, missing;
  const grpc::Status a = list("hidden/base", &existing);
  const grpc::Status b = list("hidden/nothing", &missing);
  EXPECT_EQ(a.error_code(), b.error_code()) << a.error_message() << " / " << b.error_message();
  for (const auto* response : {&existing, &missing}) {
    for (const v1::Frame& frame : response->frames()) {
      EXPECT_EQ(frame.name().rfind("robot1/", 0), 0u) << frame.name();
    }
  }
  // An existing root's readable descendants stay listed; a missing one lists nothing.
  EXPECT_EQ(existing.frames_size(), 2);
  EXPECT_EQ(missing.frames_size(), 0);
  // Inside the prefix a missing root is NOT_FOUND as before.
  EXPECT_EQ(list("robot1/nothing", &missing).error_code(), StatusCode::NOT_FOUND);
}

// Pages count the frames the caller may read: a credential limited to robot1/ pages through
// its own frames only, and total_size counts those. A WatchTree snapshot alike; a token is the
// caller's own (another credential's is another listing's).
TEST_F(PrefixAccessTest, PagesHoldOnlyReadableFrames) {
  v1::PutFramesRequest put;
  for (int i = 0; i < 30; ++i) {
    *put.add_operations() = Static(absl::StrCat("hidden/h", i), "world", Translation(i, 0, 0));
    *put.add_operations() = Static(absl::StrCat("robot1/r", i), "world", Translation(i, 1, 0));
  }
  {
    grpc::ClientContext context;
    Authorize(context, "tok-admin");
    v1::PutFramesResponse response;
    ASSERT_GRPC_OK(tcp_->PutFrames(&context, put, &response));
  }
  v1::ListFramesRequest request;
  request.set_page_size(7);
  std::vector<std::string> names;
  v1::ListFramesResponse page;
  std::string admin_token;
  do {
    grpc::ClientContext context;
    Authorize(context, "tok-r1");
    ASSERT_GRPC_OK(tcp_->ListFrames(&context, request, &page));
    EXPECT_EQ(page.total_size(), 33);  // robot1/base, robot1/arm, robot1/cam and 30 more
    EXPECT_TRUE(page.frames_size() == 7 || page.next_page_token().empty()) << page.frames_size();
    for (const v1::Frame& frame : page.frames()) {
      EXPECT_EQ(frame.name().rfind("robot1/", 0), 0u) << frame.name();
      names.push_back(frame.name());
    }
    request.set_page_token(page.next_page_token());
  } while (!page.next_page_token().empty());
  EXPECT_EQ(names.size(), 33u);
  // The admin's listing has its own token, which robot1 cannot use.
  {
    grpc::ClientContext context;
    Authorize(context, "tok-admin");
    v1::ListFramesRequest admin;
    admin.set_page_size(7);
    ASSERT_GRPC_OK(tcp_->ListFrames(&context, admin, &page));
    EXPECT_EQ(page.total_size(), 65);
    request.set_page_token(page.next_page_token());
  }
  grpc::ClientContext context;
  Authorize(context, "tok-r1");
  const grpc::Status other = tcp_->ListFrames(&context, request, &page);
  EXPECT_GRPC_ERROR(other, StatusCode::INVALID_ARGUMENT, "belongs to another listing");
  EXPECT_EQ(DetailOf(other).field(), "page_token");
}

// A refused delete never names a frame the caller may not read.
TEST_F(PrefixAccessTest, RefusedDeleteNamesNoFrameOutsideThePrefix) {
  grpc::ClientContext admin;
  Authorize(admin, "tok-admin");
  v1::PutFramesRequest put;
  *put.add_operations() = Static("hidden/tool", "robot1/arm", Translation(0, 0, 0));
  v1::PutFramesResponse put_response;
  ASSERT_GRPC_OK(tcp_->PutFrames(&admin, put, &put_response));
  grpc::ClientContext context;
  Authorize(context, "tok-r1");
  v1::DeleteFramesRequest del;
  del.add_names("robot1/arm");
  v1::DeleteFramesResponse response;
  const grpc::Status refused = tcp_->DeleteFrames(&context, del, &response);
  EXPECT_EQ(refused.error_code(), StatusCode::FAILED_PRECONDITION) << refused.error_message();
  EXPECT_EQ(refused.error_message().find("hidden"), std::string::npos) << refused.error_message();
  EXPECT_EQ(refused.error_details().find("hidden"), std::string::npos);
  EXPECT_EQ(DetailOf(refused).frame(), "robot1/arm");
  EXPECT_EQ(DetailOf(refused).field(), "names[0]");
}

// A reload that revokes a token ends its open watches with UNAUTHENTICATED; one that narrows
// a credential's prefixes so that the watched frames are outside ends them with
// PERMISSION_DENIED; the admin's stream goes on.
TEST_F(PrefixAccessTest, ReloadEndsWatchesTheCredentialNoLongerAllows) {
  auto open_tree = [this](grpc::ClientContext& context, const std::string& token,
                          const std::string& root) {
    Authorize(context, token);
    v1::WatchTreeRequest request;
    request.set_root(root);
    auto reader = tcp_->WatchTree(&context, request);
    v1::WatchTreeEvent event;
    EXPECT_TRUE(reader->Read(&event));
    return reader;
  };
  grpc::ClientContext tree_context, admin_context, transform_context;
  auto tree = open_tree(tree_context, "tok-r1", "robot1/base");
  auto admin_tree = open_tree(admin_context, "tok-admin", "");
  Authorize(transform_context, "tok-r1");
  v1::WatchTransformRequest watch;
  watch.mutable_lookup()->set_target_frame("robot1/cam");
  watch.mutable_lookup()->set_source_frame("robot1/arm");
  auto transform = tcp_->WatchTransform(&transform_context, watch);
  v1::WatchTransformEvent transform_event;
  ASSERT_TRUE(transform->Read(&transform_event));

  WriteAuth(false);
  ASSERT_TRUE(server_->ReloadAuth().ok());
  v1::WatchTreeEvent event;
  while (tree->Read(&event)) {
  }
  const grpc::Status tree_status = tree->Finish();
  EXPECT_EQ(tree_status.error_code(), StatusCode::UNAUTHENTICATED) << tree_status.error_message();
  EXPECT_NE(tree_status.error_message().find("credentials reloaded"), std::string::npos);
  EXPECT_EQ(DetailOf(tree_status).code(), static_cast<int>(StatusCode::UNAUTHENTICATED));
  while (transform->Read(&transform_event)) {
  }
  EXPECT_EQ(transform->Finish().error_code(), StatusCode::UNAUTHENTICATED);
  // The admin's stream still delivers.
  grpc::ClientContext put_context;
  Authorize(put_context, "tok-admin");
  v1::PutFramesRequest put;
  *put.add_operations() = Static("robot1/cam", "world", Translation(0, 0, 3));
  v1::PutFramesResponse put_response;
  ASSERT_GRPC_OK(tcp_->PutFrames(&put_context, put, &put_response));
  ASSERT_TRUE(admin_tree->Read(&event));
  EXPECT_EQ(event.revision(), put_response.revision());
  admin_context.TryCancel();
  while (admin_tree->Read(&event)) {
  }
  admin_tree->Finish();

  // Narrowed prefixes: the token is known, but robot1/base is no longer its frame.
  {
    std::ofstream out(auth_file_, std::ios::trunc);
    out << "sha256:" << server::Sha256Hex("tok-admin") << " admin admin\n"
        << "sha256:" << server::Sha256Hex("tok-r1") << " robot1 write robot1/\n";
  }
  ASSERT_TRUE(server_->ReloadAuth().ok());
  grpc::ClientContext narrowed_context;
  auto narrowed = open_tree(narrowed_context, "tok-r1", "robot1/base");
  {
    std::ofstream out(auth_file_, std::ios::trunc);
    out << "sha256:" << server::Sha256Hex("tok-admin") << " admin admin\n"
        << "sha256:" << server::Sha256Hex("tok-r1") << " robot1 write robot1/arm\n";
  }
  ASSERT_TRUE(server_->ReloadAuth().ok());
  while (narrowed->Read(&event)) {
  }
  const grpc::Status narrowed_status = narrowed->Finish();
  EXPECT_EQ(narrowed_status.error_code(), StatusCode::PERMISSION_DENIED)
      << narrowed_status.error_message();
  EXPECT_EQ(DetailOf(narrowed_status).frame(), "robot1/base");
  EXPECT_EQ(DetailOf(narrowed_status).field(), "root");
}

}  // namespace
}  // namespace frametree::testing
