// Authorization through a real channel: every RPC x every kind of caller x a frame inside or
// outside the caller's prefix, and what a refused call leaves behind (nothing).
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <functional>
#include <map>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "google/protobuf/util/message_differencer.h"
#include "server/auth.h"
#include "service_test_util.h"

namespace frametree::testing {
namespace {

using grpc::StatusCode;
using server::Role;

// A caller of the matrix: its token ("" = none) and what it may do.
struct Who {
  std::string label;
  std::string token;
  bool known = true;
  Role role = Role::kRead;
  bool limited = false;  // to the prefix robot1/
};

const std::vector<Who>& Callers() {
  static const auto* const kCallers = new std::vector<Who>{
      {"no_credentials", "", false},
      {"unknown_token", "not-a-listed-token", false},
      {"reader", "tok-reader", true, Role::kRead},
      {"writer", "tok-writer", true, Role::kWrite},
      {"admin", "tok-admin", true, Role::kAdmin},
      {"robot1_reader", "tok-r1-reader", true, Role::kRead, true},
      {"robot1_writer", "tok-r1-writer", true, Role::kWrite, true},
  };
  return *kCallers;
}

std::string AuthFileText() {
  std::string text = "# written by auth_service_test\n";
  for (const Who& who : Callers()) {
    if (!who.known) continue;
    absl::StrAppend(&text, "sha256:", server::Sha256Hex(who.token), " ", who.label, " ",
                    server::RoleName(who.role), who.limited ? " robot1/" : "", "\n");
  }
  return text;
}

class AuthServiceTest : public ServiceFixture {
 protected:
  void SetUp() override {
    auth_file_ = absl::StrCat(::testing::TempDir(), "/frametree-auth-", getpid(), ".txt");
    WriteAuthFile(AuthFileText());
    // A durable store, so that "nothing changed" covers what is on disk too.
    store_file_ = absl::StrCat(::testing::TempDir(), "/frametree-auth-", getpid(), ".db");
    std::remove(store_file_.c_str());
    StartServer(Options());
    // world ─ robot1/base ─ robot1/arm (dynamic) ; world ─ robot2/base
    v1::PutFramesRequest put;
    *put.add_operations() = Root("world");
    *put.add_operations() = Static("robot1/base", "world", Translation(1, 0, 0));
    *put.add_operations() = Dynamic("robot1/arm", "robot1/base", now_ns_, Translation(0, 1, 0));
    *put.add_operations() = Static("robot2/base", "world", Translation(0, 0, 1));
    v1::PutFramesResponse response;
    ASSERT_TRUE(Put(put, "tok-admin", &response).ok());
  }
  void TearDown() override {
    server_.reset();
    std::remove(auth_file_.c_str());
    for (const char* suffix : {"", "-wal", "-shm"}) {
      std::remove(absl::StrCat(store_file_, suffix).c_str());
    }
  }

  server::ServerOptions Options() const {
    server::ServerOptions options;
    options.store = store_file_;
    options.auth.file = auth_file_;
    options.auth.read_outside_prefix = read_outside_prefix_;
    return options;
  }

  void WriteAuthFile(const std::string& text) {
    std::ofstream out(auth_file_, std::ios::trunc);
    out << text;
  }

  static void Authorize(grpc::ClientContext& context, const std::string& token) {
    if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  }

  grpc::Status Put(const v1::PutFramesRequest& request, const std::string& token,
                   v1::PutFramesResponse* response) {
    grpc::ClientContext context;
    Authorize(context, token);
    return stub_->PutFrames(&context, request, response);
  }

  // The whole tree as the admin sees it, with its revision.
  v1::ListFramesResponse TreeDump() {
    grpc::ClientContext context;
    Authorize(context, "tok-admin");
    v1::ListFramesRequest request;
    v1::ListFramesResponse response;
    grpc::Status status = stub_->ListFrames(&context, request, &response);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return response;
  }

  // Equal trees: MessageDifferencer compares doubles by value (the store may give back -0 as
  // 0, which DebugString would tell apart).
  static bool Same(const v1::ListFramesResponse& a, const v1::ListFramesResponse& b) {
    google::protobuf::util::MessageDifferencer differencer;
    differencer.set_message_field_comparison(
        google::protobuf::util::MessageDifferencer::EQUIVALENT);
    return differencer.Compare(a, b);
  }

  // One RPC, as `token`, on a frame inside robot1/ or outside it (robot2/ or world). Returns
  // the call's status; for LookupBatch, the status of its one entry.
  grpc::Status Call(const std::string& method, const std::string& token, bool inside) {
    grpc::ClientContext context;
    Authorize(context, token);
    const std::string mine = inside ? "robot1/base" : "robot2/base";
    v1::LookupRequest lookup;
    lookup.set_target_frame(inside ? "robot1/base" : "world");
    lookup.set_source_frame(inside ? "robot1/arm" : "robot2/base");
    if (method == "PutFrames") {
      v1::PutFramesRequest request;
      *request.add_operations() =
          Static(absl::StrCat(inside ? "robot1/" : "robot2/", "new", ++counter_), mine,
                 Translation(1, 2, 3));
      v1::PutFramesResponse response;
      return stub_->PutFrames(&context, request, &response);
    }
    if (method == "DeleteFrames") {
      // A frame made for this call, so that an allowed delete has something to delete.
      const std::string victim = absl::StrCat(inside ? "robot1/" : "robot2/", "del", ++counter_);
      v1::PutFramesRequest make;
      *make.add_operations() = Static(victim, mine, Translation(0, 0, 0));
      v1::PutFramesResponse made;
      EXPECT_TRUE(Put(make, "tok-admin", &made).ok());
      before_ = TreeDump();
      v1::DeleteFramesRequest request;
      request.add_names(victim);
      v1::DeleteFramesResponse response;
      return stub_->DeleteFrames(&context, request, &response);
    }
    if (method == "ListFrames") {
      v1::ListFramesRequest request;
      v1::ListFramesResponse response;
      grpc::Status status = stub_->ListFrames(&context, request, &response);
      listed_.clear();
      for (const v1::Frame& frame : response.frames()) listed_.push_back(frame.name());
      return status;
    }
    if (method == "GetFrame") {
      v1::GetFrameRequest request;
      request.set_name(mine);
      v1::GetFrameResponse response;
      return stub_->GetFrame(&context, request, &response);
    }
    if (method == "Lookup") {
      v1::LookupResponse response;
      return stub_->Lookup(&context, lookup, &response);
    }
    if (method == "LookupBatch") {
      v1::LookupBatchRequest request;
      *request.add_lookups() = lookup;
      v1::LookupBatchResponse response;
      grpc::Status status = stub_->LookupBatch(&context, request, &response);
      if (!status.ok()) return status;
      EXPECT_EQ(response.results_size(), 1);
      if (response.results_size() != 1 || !response.results(0).has_error()) return status;
      return grpc::Status(static_cast<StatusCode>(response.results(0).error().code()),
                          response.results(0).error().message());
    }
    if (method == "Compose") {
      v1::ComposeRequest request;
      *request.add_terms()->mutable_lookup() = lookup;
      request.add_terms()->mutable_transform()->CopyFrom(Translation(1, 0, 0));
      v1::ComposeResponse response;
      return stub_->Compose(&context, request, &response);
    }
    if (method == "Apply") {
      v1::ApplyRequest request;
      *request.mutable_transform()->mutable_lookup() = lookup;
      request.add_points(1);
      request.add_points(2);
      request.add_points(3);
      v1::ApplyResponse response;
      return stub_->Apply(&context, request, &response);
    }
    if (method == "WatchTree") {
      v1::WatchTreeRequest request;
      auto reader = stub_->WatchTree(&context, request);
      v1::WatchTreeEvent event;
      if (reader->Read(&event)) {
        listed_.clear();
        for (const v1::FrameChange& change : event.changes()) {
          listed_.push_back(change.frame().name());
        }
        context.TryCancel();
        reader->Finish();
        return grpc::Status::OK;
      }
      return reader->Finish();
    }
    if (method == "WatchTransform") {
      v1::WatchTransformRequest request;
      *request.mutable_lookup() = lookup;
      auto reader = stub_->WatchTransform(&context, request);
      v1::WatchTransformEvent event;
      if (reader->Read(&event)) {
        context.TryCancel();
        reader->Finish();
        return grpc::Status::OK;
      }
      return reader->Finish();
    }
    if (method == "GetStats") {
      v1::GetStatsRequest request;
      v1::GetStatsResponse response;
      return stub_->GetStats(&context, request, &response);
    }
    ADD_FAILURE() << "no case for method " << method;
    return grpc::Status(StatusCode::INTERNAL, "test has no case for " + method);
  }

  // What `who` calling `method` on a frame inside/outside robot1/ must get.
  StatusCode Expected(const Who& who, const std::string& method, bool inside) const {
    if (!who.known) return StatusCode::UNAUTHENTICATED;
    const bool write = method == "PutFrames" || method == "DeleteFrames";
    const Role needed = write ? Role::kWrite : method == "GetStats" ? Role::kAdmin : Role::kRead;
    if (who.role < needed) return StatusCode::PERMISSION_DENIED;
    // Listing and watching the tree filter what a limited caller sees instead of failing.
    if (method == "ListFrames" || method == "WatchTree" || method == "GetStats") {
      return StatusCode::OK;
    }
    const bool allowed = !who.limited || inside || (!write && read_outside_prefix_);
    return allowed ? StatusCode::OK : StatusCode::PERMISSION_DENIED;
  }

  bool read_outside_prefix_ = false;
  std::string auth_file_;
  std::string store_file_;
  int counter_ = 0;
  v1::ListFramesResponse before_;
  std::vector<std::string> listed_;
};

// Every method of the service, from its descriptor: a new RPC without a case here fails.
std::vector<std::string> ServiceMethods() {
  std::vector<std::string> methods;
  const google::protobuf::ServiceDescriptor* descriptor =
      google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(
          v1::FrameTree::service_full_name());
  EXPECT_NE(descriptor, nullptr);
  if (descriptor == nullptr) return methods;
  for (int i = 0; i < descriptor->method_count(); ++i) {
    methods.push_back(descriptor->method(i)->name());
  }
  return methods;
}

TEST_F(AuthServiceTest, EveryRpcEveryCallerInsideAndOutsideThePrefix) {
  const std::vector<std::string> methods = ServiceMethods();
  ASSERT_EQ(methods.size(), 11u) << "a new RPC: add it to Call() and Expected()";
  int checked = 0;
  for (const std::string& method : methods) {
    for (const Who& who : Callers()) {
      for (const bool inside : {true, false}) {
        SCOPED_TRACE(
            absl::StrCat(method, " as ", who.label, inside ? " inside" : " outside", " robot1/"));
        before_ = TreeDump();
        const grpc::Status status = Call(method, who.token, inside);
        const StatusCode expected = Expected(who, method, inside);
        EXPECT_EQ(status.error_code(), expected) << status.error_message();
        if (expected == StatusCode::PERMISSION_DENIED) {
          // The message names the caller and either the frame or the method and roles.
          EXPECT_NE(status.error_message().find(who.label), std::string::npos)
              << status.error_message();
          EXPECT_NE(status.error_message().find("role"), std::string::npos)
              << status.error_message();
        }
        if (expected != StatusCode::OK) {
          EXPECT_TRUE(Same(TreeDump(), before_)) << "a refused call changed the tree";
        }
        if (status.ok() && who.limited && (method == "ListFrames" || method == "WatchTree")) {
          EXPECT_FALSE(listed_.empty());
          for (const std::string& name : listed_) {
            EXPECT_TRUE(absl::StartsWith(name, "robot1/")) << name << " shown to " << who.label;
          }
        }
        ++checked;
      }
    }
  }
  EXPECT_EQ(checked, 11 * 7 * 2);
  // What is stored is what was served: a server restarted on the file has the same tree.
  const v1::ListFramesResponse served = TreeDump();
  StartServer(Options());
  const v1::ListFramesResponse stored = TreeDump();
  EXPECT_TRUE(Same(stored, served)) << stored.DebugString() << "\nserved:\n"
                                    << served.DebugString();
}

class AuthReadOutsidePrefixTest : public AuthServiceTest {
 protected:
  void SetUp() override {
    read_outside_prefix_ = true;
    AuthServiceTest::SetUp();
  }
};

TEST_F(AuthReadOutsidePrefixTest, LimitedCallersReadEverywhereButWriteOnlyTheirOwn) {
  for (const std::string method : {"Lookup", "GetFrame", "WatchTransform", "PutFrames"}) {
    for (const Who& who : Callers()) {
      if (!who.limited) continue;
      SCOPED_TRACE(absl::StrCat(method, " as ", who.label));
      EXPECT_EQ(Call(method, who.token, false).error_code(), Expected(who, method, false));
    }
  }
  EXPECT_EQ(Call("PutFrames", "tok-r1-writer", false).error_code(), StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(Call("Lookup", "tok-r1-writer", false).error_code(), StatusCode::OK);
}

TEST_F(AuthServiceTest, ErrorsNameTheFrameFieldAndRole) {
  v1::PutFramesRequest put;
  *put.add_operations() = Static("robot1/ok", "robot1/base", Translation(0, 0, 0));
  *put.add_operations() = Static("robot2/arm", "robot2/base", Translation(0, 0, 0));
  v1::PutFramesResponse response;
  EXPECT_GRPC_ERROR(Put(put, "tok-r1-writer", &response), StatusCode::PERMISSION_DENIED,
                    "operations[1].upsert.name: 'robot1_writer' (role write, frames robot1/) "
                    "may not write frame 'robot2/arm'");
  EXPECT_GRPC_ERROR(Put(put, "tok-reader", &response), StatusCode::PERMISSION_DENIED,
                    "PutFrames needs role write; 'reader' has role read");
  EXPECT_GRPC_ERROR(Put(put, "", &response), StatusCode::UNAUTHENTICATED, "no credentials");
  EXPECT_GRPC_ERROR(Put(put, "nope", &response), StatusCode::UNAUTHENTICATED, "unknown token");
  // The whole batch was refused: robot1/ok was not written either.
  grpc::ClientContext context;
  Authorize(context, "tok-admin");
  v1::GetFrameRequest get;
  get.set_name("robot1/ok");
  v1::GetFrameResponse frame;
  EXPECT_EQ(stub_->GetFrame(&context, get, &frame).error_code(), StatusCode::NOT_FOUND);
}

TEST_F(AuthServiceTest, MalformedAuthorizationIsUnauthenticated) {
  grpc::ClientContext context;
  context.AddMetadata("authorization", "Basic dXNlcjpwYXNz");
  v1::GetStatsRequest request;
  v1::GetStatsResponse response;
  EXPECT_GRPC_ERROR(stub_->GetStats(&context, request, &response), StatusCode::UNAUTHENTICATED,
                    "expected 'Bearer <token>'");
}

TEST_F(AuthServiceTest, RecursiveDeleteMayNotReachAnotherPrefix) {
  // robot2 hangs a frame of its own under robot1's arm: robot1 may no longer delete its arm's
  // subtree, since that would delete robot2's frame.
  v1::PutFramesRequest put;
  *put.add_operations() = Static("robot2/tool", "robot1/arm", Translation(0, 0, 0));
  v1::PutFramesResponse response;
  ASSERT_TRUE(Put(put, "tok-writer", &response).ok());
  const v1::ListFramesResponse before = TreeDump();
  grpc::ClientContext context;
  Authorize(context, "tok-r1-writer");
  v1::DeleteFramesRequest del;
  del.add_names("robot1/base");
  del.set_recursive(true);
  v1::DeleteFramesResponse deleted;
  // The refusal names the subtree, never the frame outside the prefix it holds.
  const grpc::Status refused = stub_->DeleteFrames(&context, del, &deleted);
  EXPECT_GRPC_ERROR(refused, StatusCode::PERMISSION_DENIED,
                    "names[0]: 'robot1_writer' may not delete the subtree of 'robot1/base': it "
                    "holds frames outside the credential's prefixes");
  EXPECT_EQ(refused.error_message().find("robot2"), std::string::npos) << refused.error_message();
  EXPECT_EQ(refused.error_details().find("robot2"), std::string::npos);
  EXPECT_EQ(DetailOf(refused).frame(), "robot1/base");
  EXPECT_EQ(DetailOf(refused).field(), "names[0]");
  EXPECT_TRUE(Same(TreeDump(), before));
  // The same through PutFrames' delete operation.
  v1::PutFramesRequest put_delete;
  put_delete.add_operations()->mutable_delete_()->set_name("robot1/arm");
  put_delete.mutable_operations(0)->mutable_delete_()->set_recursive(true);
  EXPECT_EQ(Put(put_delete, "tok-r1-writer", &response).error_code(),
            StatusCode::PERMISSION_DENIED);
  EXPECT_TRUE(Same(TreeDump(), before));
  // Without robot2's frame in it, the subtree is robot1's to delete.
  grpc::ClientContext context2;
  Authorize(context2, "tok-writer");
  v1::DeleteFramesRequest remove_tool;
  remove_tool.add_names("robot2/tool");
  ASSERT_TRUE(stub_->DeleteFrames(&context2, remove_tool, &deleted).ok());
  grpc::ClientContext context3;
  Authorize(context3, "tok-r1-writer");
  EXPECT_GRPC_OK(stub_->DeleteFrames(&context3, del, &deleted));
  EXPECT_EQ(deleted.deleted_size(), 2);
}

TEST_F(AuthServiceTest, DeleteWithChildrenNamesAnExampleOnlyToWhoMayReadIt) {
  v1::PutFramesRequest put;
  *put.add_operations() = Static("robot2/tool", "robot1/arm", Translation(0, 0, 0));
  v1::PutFramesResponse response;
  ASSERT_TRUE(Put(put, "tok-writer", &response).ok());
  v1::DeleteFramesRequest del;
  del.add_names("robot1/arm");
  v1::DeleteFramesResponse deleted;
  grpc::ClientContext inside;
  Authorize(inside, "tok-r1-writer");
  const grpc::Status refused = stub_->DeleteFrames(&inside, del, &deleted);
  EXPECT_EQ(refused.error_code(), StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(refused.error_message(),
            "names[0]: frame 'robot1/arm' has 1 child frame(s); set recursive to delete its "
            "subtree");
  EXPECT_EQ(refused.error_details().find("robot2"), std::string::npos);
  EXPECT_EQ(DetailOf(refused).frame(), "robot1/arm");
  EXPECT_EQ(DetailOf(refused).field(), "names[0]");
  grpc::ClientContext everywhere;
  Authorize(everywhere, "tok-writer");
  EXPECT_EQ(stub_->DeleteFrames(&everywhere, del, &deleted).error_message(),
            "names[0]: frame 'robot1/arm' has 1 child frame(s) (e.g. 'robot2/tool'); set "
            "recursive to delete its subtree");
}

TEST_F(AuthServiceTest, HistoryLimitsNeedAdmin) {
  v1::PutFramesRequest put;
  *put.add_operations() = Dynamic("robot1/arm", "robot1/base", now_ns_ + 1, Translation(0, 2, 0));
  put.mutable_operations(0)->mutable_upsert()->set_max_samples(5);
  v1::PutFramesResponse response;
  EXPECT_GRPC_ERROR(Put(put, "tok-r1-writer", &response), StatusCode::PERMISSION_DENIED,
                    "setting history limits (operations[0].upsert.history_window / "
                    "operations[0].upsert.max_samples) of frame 'robot1/arm' needs role admin");
  EXPECT_GRPC_OK(Put(put, "tok-admin", &response));
  // Without the limits, the writer's sample goes in.
  put.mutable_operations(0)->mutable_upsert()->clear_max_samples();
  *put.mutable_operations(0)->mutable_upsert()->mutable_samples(0)->mutable_stamp() =
      Stamp(now_ns_ + 2);
  EXPECT_GRPC_OK(Put(put, "tok-r1-writer", &response));
}

TEST_F(AuthServiceTest, WritesRecordTheCredentialsNameAsAuthority) {
  v1::PutFramesRequest put;
  *put.add_operations() = Static("robot1/cam", "robot1/base", Translation(0, 0, 0));
  put.set_authority("i-claim-to-be-someone-else");
  v1::PutFramesResponse response;
  ASSERT_TRUE(Put(put, "tok-r1-writer", &response).ok());
  grpc::ClientContext context;
  Authorize(context, "tok-reader");
  v1::GetFrameRequest get;
  get.set_name("robot1/cam");
  v1::GetFrameResponse frame;
  ASSERT_TRUE(stub_->GetFrame(&context, get, &frame).ok());
  EXPECT_EQ(frame.frame().authority(), "robot1_writer");
}

TEST_F(AuthServiceTest, ReaderWatchSeesOnlyItsPrefix) {
  grpc::ClientContext context;
  Authorize(context, "tok-r1-reader");
  v1::WatchTreeRequest request;
  auto reader = stub_->WatchTree(&context, request);
  v1::WatchTreeEvent event;
  ASSERT_TRUE(reader->Read(&event));  // the current tree, filtered
  ASSERT_TRUE(event.snapshot());
  for (const v1::FrameChange& change : event.changes()) {
    EXPECT_TRUE(absl::StartsWith(change.frame().name(), "robot1/")) << change.frame().name();
  }
  EXPECT_EQ(event.changes_size(), 2);
  // A change of robot2's frames only is not sent; the next event is robot1's.
  v1::PutFramesRequest other;
  *other.add_operations() = Static("robot2/base", "world", Translation(5, 5, 5));
  v1::PutFramesResponse response;
  ASSERT_TRUE(Put(other, "tok-admin", &response).ok());
  v1::PutFramesRequest mixed;
  *mixed.add_operations() = Static("robot2/base", "world", Translation(6, 6, 6));
  *mixed.add_operations() = Static("robot1/base", "world", Translation(7, 7, 7));
  ASSERT_TRUE(Put(mixed, "tok-admin", &response).ok());
  ASSERT_TRUE(reader->Read(&event));
  EXPECT_EQ(event.revision(), response.revision());
  ASSERT_EQ(event.changes_size(), 1);
  EXPECT_EQ(event.changes(0).frame().name(), "robot1/base");
  context.TryCancel();
  reader->Finish();
}

TEST_F(AuthServiceTest, ReloadTakesEffectOnTheSameChannel) {
  v1::GetStatsRequest request;
  v1::GetStatsResponse response;
  {
    grpc::ClientContext context;
    Authorize(context, "tok-admin");
    ASSERT_TRUE(stub_->GetStats(&context, request, &response).ok());
  }
  WriteAuthFile(absl::StrCat("sha256:", server::Sha256Hex("tok-new-admin"), " newadmin admin\n"));
  ASSERT_TRUE(server_->authorizer().Reload().ok());
  {
    grpc::ClientContext context;
    Authorize(context, "tok-admin");
    EXPECT_GRPC_ERROR(stub_->GetStats(&context, request, &response), StatusCode::UNAUTHENTICATED,
                      "unknown token");
  }
  {
    grpc::ClientContext context;
    Authorize(context, "tok-new-admin");
    EXPECT_GRPC_OK(stub_->GetStats(&context, request, &response));
  }
  // A broken file is refused and the policy in force stays.
  WriteAuthFile("sha256:zz broken\n");
  absl::Status reload = server_->authorizer().Reload();
  EXPECT_EQ(reload.code(), absl::StatusCode::kInvalidArgument);
  {
    grpc::ClientContext context;
    Authorize(context, "tok-new-admin");
    EXPECT_GRPC_OK(stub_->GetStats(&context, request, &response));
  }
}

}  // namespace
}  // namespace frametree::testing
