// Service tests over a TCP channel to the real server assembly: every documented error code
// carries an ErrorDetail that names the frame, the wire field and, where relevant, the edge
// and the revision; every string in a reply is valid UTF-8; a request body that does not parse
// is INVALID_ARGUMENT for every method; a result that overflows double is an error.
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <future>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "google/protobuf/descriptor.h"
#include "server/auth.h"
#include "server/errors.h"
#include "service_test_util.h"

namespace frametree::testing {
namespace {

using grpc::StatusCode;

// Valid UTF-8 (the C++ protobuf runtime's own check is what fails a client's parse).
bool IsValidUtf8(const std::string& s) { return server::ValidUtf8(s, s.size()) == s; }

// A server with an auth file (an admin and a reader limited to robot1/), reached over TCP.
class ErrorDetailTest : public ServiceFixture {
 public:  // the table's rows call in
  void SetUp() override {
    auth_file_ = absl::StrCat(::testing::TempDir(), "/frametree-detail-", getpid(), ".txt");
    {
      std::ofstream out(auth_file_, std::ios::trunc);
      out << "sha256:" << server::Sha256Hex("tok-admin") << " admin admin\n"
          << "sha256:" << server::Sha256Hex("tok-r1") << " robot1_reader read robot1/\n";
    }
    server::ServerOptions options;
    options.auth.file = auth_file_;
    options.tree.retained_revisions = 4;
    StartServer(options);
    tcp_ = v1::FrameTree::NewStub(grpc::CreateChannel(absl::StrCat("127.0.0.1:", server_->port()),
                                                      grpc::InsecureChannelCredentials()));
    // world ─ a ─ b (static); world ─ arm (dynamic, samples at t0 and t0 + 1 s)
    v1::PutFramesRequest put;
    *put.add_operations() = Root("world");
    *put.add_operations() = Static("a", "world", Translation(1, 0, 0));
    *put.add_operations() = Static("b", "a", Translation(0, 1, 0));
    *put.add_operations() = Dynamic("arm", "world", t0_, Translation(0, 0, 1));
    v1::PutFramesResponse response;
    ASSERT_GRPC_OK_(Put(put, &response));
    *put.mutable_operations(0) = Dynamic("arm", "world", t0_ + 1'000'000'000, Translation(0, 0, 2));
    put.mutable_operations()->DeleteSubrange(1, 3);
    ASSERT_GRPC_OK_(Put(put, &response));
  }
  void TearDown() override {
    server_.reset();
    std::remove(auth_file_.c_str());
  }

  static void ASSERT_GRPC_OK_(const grpc::Status& s) {
    ASSERT_TRUE(s.ok()) << s.error_code() << ": " << s.error_message();
  }

  void Authorize(grpc::ClientContext& context, const std::string& token = "tok-admin") {
    if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  }
  grpc::Status Put(const v1::PutFramesRequest& request, v1::PutFramesResponse* response) {
    grpc::ClientContext context;
    Authorize(context);
    return tcp_->PutFrames(&context, request, response);
  }
  void BeginShutdown() { server_->service().BeginShutdown(absl::Now()); }
  int64_t Revision() {
    grpc::ClientContext context;
    Authorize(context);
    v1::GetStatsResponse stats;
    EXPECT_TRUE(tcp_->GetStats(&context, v1::GetStatsRequest(), &stats).ok());
    return stats.revision();
  }

  const int64_t t0_ = 1'700'000'000'000'000'000;
  std::string auth_file_;
  std::unique_ptr<v1::FrameTree::Stub> tcp_;
};

// One row of the table: a call that fails, and what its detail must say ("" = must be empty;
// kAny = must be set, any value).
struct Row {
  std::string label;
  StatusCode code;
  std::string frame;
  std::string field;
  std::string edge;
  bool revision = false;  // detail.revision is the tree's revision
  std::function<grpc::Status(ErrorDetailTest&, v1::FrameTree::Stub&)> call;
};

template <typename Request, typename Response>
using Rpc = grpc::Status (v1::FrameTree::Stub::*)(grpc::ClientContext*, const Request&, Response*);

template <typename Request, typename Response>
std::function<grpc::Status(ErrorDetailTest&, v1::FrameTree::Stub&)> As(const std::string& token,
                                                                       Rpc<Request, Response> rpc,
                                                                       Request request) {
  return [token, rpc, request](ErrorDetailTest&, v1::FrameTree::Stub& stub) {
    grpc::ClientContext context;
    if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    Response response;
    return (stub.*rpc)(&context, request, &response);
  };
}

template <typename Request, typename Response>
std::function<grpc::Status(ErrorDetailTest&, v1::FrameTree::Stub&)> Admin(
    Rpc<Request, Response> rpc, Request request) {
  return As("tok-admin", rpc, std::move(request));
}

v1::PutFramesRequest PutOf(std::vector<v1::FrameOperation> ops) {
  v1::PutFramesRequest put;
  for (auto& op : ops) *put.add_operations() = std::move(op);
  return put;
}
v1::LookupRequest LookupOf(const std::string& target, const std::string& source) {
  v1::LookupRequest lookup;
  lookup.set_target_frame(target);
  lookup.set_source_frame(source);
  return lookup;
}

TEST_F(ErrorDetailTest, EveryDocumentedCodeNamesFrameFieldEdgeAndRevision) {
  using S = v1::FrameTree::Stub;
  std::vector<Row> rows;
  {
    v1::FrameOperation bad = Static("c", "a", Pose(2, 0, 0, 0, 0, 0, 0));  // |q| = 2
    rows.push_back({"bad rotation", StatusCode::INVALID_ARGUMENT, "c",
                    "operations[0].upsert.pose.rotation_translation.rotation", "", false,
                    Admin(&S::PutFrames, PutOf({bad}))});
    rows.push_back(
        {"bad parent name", StatusCode::INVALID_ARGUMENT, "bad parent",
         "operations[0].upsert.parent", "", false,
         Admin(&S::PutFrames, PutOf({Static("c", "bad parent", Translation(0, 0, 0))}))});
    v1::GetFrameRequest get;
    get.set_name("//x");
    rows.push_back({"bad name", StatusCode::INVALID_ARGUMENT, "//x", "name", "", false,
                    Admin(&S::GetFrame, get)});
    v1::ComposeRequest compose;
    *compose.add_terms()->mutable_lookup() = LookupOf("world", "a");
    compose.mutable_terms(0)->mutable_lookup()->set_mode(v1::TIME_MODE_AT);
    rows.push_back({"lookup without time", StatusCode::INVALID_ARGUMENT, "", "terms[0].lookup.time",
                    "", false, Admin(&S::Compose, compose)});
  }
  {
    v1::GetFrameRequest get;
    get.set_name("nope");
    rows.push_back({"GetFrame unknown", StatusCode::NOT_FOUND, "nope", "name", "", false,
                    Admin(&S::GetFrame, get)});
    v1::ListFramesRequest list;
    list.set_root("nope");
    rows.push_back({"ListFrames unknown root", StatusCode::NOT_FOUND, "nope", "root", "", false,
                    Admin(&S::ListFrames, list)});
    v1::DeleteFramesRequest del;
    del.add_names("a");
    del.add_names("nope");
    del.set_recursive(true);
    rows.push_back({"DeleteFrames unknown", StatusCode::NOT_FOUND, "nope", "names[1]", "", true,
                    Admin(&S::DeleteFrames, del)});
    rows.push_back({"PutFrames unknown parent", StatusCode::NOT_FOUND, "nope",
                    "operations[0].upsert.parent", "", true,
                    Admin(&S::PutFrames, PutOf({Static("c", "nope", Translation(0, 0, 0))}))});
    v1::FrameOperation delete_op;
    delete_op.mutable_delete_()->set_name("nope");
    rows.push_back({"delete operation unknown", StatusCode::NOT_FOUND, "nope",
                    "operations[0].delete.name", "", true,
                    Admin(&S::PutFrames, PutOf({delete_op}))});
    rows.push_back({"Lookup unknown source", StatusCode::NOT_FOUND, "nope", "source_frame", "",
                    true, Admin(&S::Lookup, LookupOf("world", "nope"))});
  }
  {
    v1::DeleteFramesRequest del;
    del.add_names("a");
    rows.push_back({"delete with children", StatusCode::FAILED_PRECONDITION, "a", "names[0]", "",
                    true, Admin(&S::DeleteFrames, del)});
    rows.push_back({"re-parent into a cycle", StatusCode::FAILED_PRECONDITION, "a",
                    "operations[0].upsert.parent", "", true,
                    Admin(&S::PutFrames, PutOf({Static("a", "b", Translation(0, 0, 0))}))});
    v1::PutFramesRequest other_tree = PutOf({Root("island")});
    rows.push_back({"lookup across trees", StatusCode::FAILED_PRECONDITION, "island",
                    "source_frame", "", true, [other_tree](ErrorDetailTest& t, S& stub) {
                      v1::PutFramesResponse r;
                      EXPECT_TRUE(t.Put(other_tree, &r).ok());
                      grpc::ClientContext context;
                      t.Authorize(context);
                      v1::LookupResponse response;
                      return stub.Lookup(&context, LookupOf("world", "island"), &response);
                    }});
  }
  {
    v1::LookupRequest late = LookupOf("world", "arm");
    late.set_mode(v1::TIME_MODE_AT);
    *late.mutable_time() = Stamp(t0_ + 5'000'000'000);
    rows.push_back({"time outside the history", StatusCode::OUT_OF_RANGE, "arm", "time", "arm",
                    true, Admin(&S::Lookup, late)});
    v1::GetFrameRequest old;
    old.set_name("a");
    old.set_at_revision(1);
    rows.push_back({"revision no longer retained", StatusCode::OUT_OF_RANGE, "", "at_revision", "",
                    true, [old](ErrorDetailTest& t, S& stub) {
                      for (int i = 0; i < 6; ++i) {  // retained_revisions = 4
                        v1::PutFramesResponse r;
                        EXPECT_TRUE(
                            t.Put(PutOf({Static("a", "world", Translation(i, 0, 0))}), &r).ok());
                      }
                      grpc::ClientContext context;
                      t.Authorize(context);
                      v1::GetFrameResponse response;
                      return stub.GetFrame(&context, old, &response);
                    }});
    rows.push_back({"lookup overflows double", StatusCode::OUT_OF_RANGE, "far1", "", "far1", true,
                    [](ErrorDetailTest& t, S& stub) {
                      v1::PutFramesResponse r;
                      EXPECT_TRUE(t.Put(PutOf({Static("far1", "world", Translation(1.7e308, 0, 0)),
                                               Static("far2", "far1", Translation(1.7e308, 0, 0))}),
                                        &r)
                                      .ok());
                      grpc::ClientContext context;
                      t.Authorize(context);
                      v1::LookupResponse response;
                      return stub.Lookup(&context, LookupOf("world", "far2"), &response);
                    }});
  }
  {
    v1::PutFramesRequest cas = PutOf({Static("a", "world", Translation(0, 0, 0))});
    cas.mutable_expected_revision()->set_value(1);
    rows.push_back({"expected_revision mismatch", StatusCode::ABORTED, "", "expected_revision", "",
                    true, Admin(&S::PutFrames, cas)});
  }
  {
    v1::ComposeRequest compose;
    for (int i = 0; i < 10'001; ++i)
      *compose.add_terms()->mutable_transform() = Translation(0, 0, 0);
    rows.push_back({"too many terms", StatusCode::RESOURCE_EXHAUSTED, "", "terms", "", false,
                    Admin(&S::Compose, compose)});
  }
  {
    v1::GetFrameRequest get;
    get.set_name("robot2/x");
    rows.push_back({"no credentials", StatusCode::UNAUTHENTICATED, "", "", "", false,
                    As("", &S::GetFrame, get)});
    rows.push_back({"outside the prefix", StatusCode::PERMISSION_DENIED, "robot2/x", "name", "",
                    false, As("tok-r1", &S::GetFrame, get)});
    rows.push_back({"role too low", StatusCode::PERMISSION_DENIED, "", "", "", false,
                    As("tok-r1", &S::GetStats, v1::GetStatsRequest())});
  }
  {
    v1::GetFrameRequest get;
    get.set_name("a");
    rows.push_back({"shutting down", StatusCode::UNAVAILABLE, "", "", "", true,
                    [get](ErrorDetailTest& t, S& stub) {
                      t.BeginShutdown();
                      grpc::ClientContext context;
                      t.Authorize(context);
                      v1::GetFrameResponse response;
                      return stub.GetFrame(&context, get, &response);
                    }});
  }
  // Every documented code has a row (README, "Errors").
  std::set<StatusCode> codes;
  for (const Row& row : rows) codes.insert(row.code);
  EXPECT_EQ(codes.size(), 9u);
  for (const Row& row : rows) {
    SCOPED_TRACE(row.label);
    const int64_t revision = Revision();
    const grpc::Status status = row.call(*this, *tcp_);
    ASSERT_EQ(status.error_code(), row.code) << status.error_message();
    EXPECT_FALSE(status.error_message().empty());
    // The internal names of the core never reach the client.
    EXPECT_EQ(status.error_message().find("ops["), std::string::npos) << status.error_message();
    const v1::ErrorDetail detail = DetailOf(status);
    EXPECT_EQ(detail.code(), static_cast<int>(row.code));
    EXPECT_EQ(detail.message(), status.error_message());
    EXPECT_EQ(detail.frame(), row.frame) << status.error_message();
    EXPECT_EQ(detail.field(), row.field) << status.error_message();
    EXPECT_EQ(detail.edge(), row.edge) << status.error_message();
    if (row.revision) {
      EXPECT_GE(detail.revision(), revision) << status.error_message();
    }
    if (!row.frame.empty()) {
      EXPECT_NE(status.error_message().find(row.frame), std::string::npos)
          << status.error_message();
    }
    if (row.code == StatusCode::OUT_OF_RANGE && row.label == "time outside the history") {
      EXPECT_EQ(detail.available_from().seconds(), t0_ / 1'000'000'000);
      EXPECT_EQ(detail.available_until().seconds(), t0_ / 1'000'000'000 + 1);
      EXPECT_EQ(detail.requested_time().seconds(), t0_ / 1'000'000'000 + 5);
    }
  }
}

// A frame name over 256 bytes with a two-byte character across byte 256: the detail's copy is
// cut on a code point boundary, so the whole LookupBatch reply parses (before: cut at byte 256,
// inside a character, and the client failed the whole reply with INTERNAL).
TEST_F(ErrorDetailTest, LongMultiByteNameGivesValidUtf8InEveryReply) {
  std::string name = "a";                        // then two-byte characters: byte 256 is inside one
  while (name.size() < 300) name += "\xc3\xa9";  // é
  v1::LookupBatchRequest batch;
  *batch.add_lookups() = LookupOf("world", name);
  *batch.add_lookups() = LookupOf("world", "b");
  // 255 bytes, then a two-byte character: byte 256 is inside it.
  *batch.add_lookups() = LookupOf(std::string(255, 'a') + "\xc3\xa9", "b");
  grpc::ClientContext context;
  Authorize(context);
  v1::LookupBatchResponse response;
  const grpc::Status status = tcp_->LookupBatch(&context, batch, &response);
  ASSERT_TRUE(status.ok()) << status.error_code() << ": " << status.error_message();
  ASSERT_EQ(response.results_size(), 3);
  for (int i : {0, 2}) {
    const v1::ErrorDetail& error = response.results(i).error();
    EXPECT_EQ(error.code(), static_cast<int>(StatusCode::INVALID_ARGUMENT));
    EXPECT_TRUE(IsValidUtf8(error.frame()));
    EXPECT_TRUE(IsValidUtf8(error.message()));
    EXPECT_LE(error.frame().size(), 256u);
    EXPECT_FALSE(error.frame().empty());
    EXPECT_EQ(error.field(),
              absl::StrCat("lookups[", i, "].", i == 0 ? "source" : "target", "_frame"));
  }
  EXPECT_EQ(name.compare(0, response.results(0).error().frame().size(),
                         response.results(0).error().frame()),
            0);
  EXPECT_EQ(response.results(0).error().frame().size(), 255u);  // "a" and 127 characters
  EXPECT_TRUE(response.results(1).has_response());
  // A unary call too: its status and detail parse.
  grpc::ClientContext get_context;
  Authorize(get_context);
  v1::GetFrameRequest get;
  get.set_name(name);
  v1::GetFrameResponse got;
  const grpc::Status refused = tcp_->GetFrame(&get_context, get, &got);
  EXPECT_EQ(refused.error_code(), StatusCode::INVALID_ARGUMENT);
  EXPECT_TRUE(IsValidUtf8(DetailOf(refused).frame()));
}

TEST(ValidUtf8, CutsOnCodePointsAndReplacesWhatIsNotUtf8) {
  EXPECT_EQ(server::ValidUtf8("abc", 2), "ab");
  EXPECT_EQ(server::ValidUtf8("a\xc3\xa9", 2), "a");  // é would not fit whole
  EXPECT_EQ(server::ValidUtf8("a\xc3\xa9", 3), "a\xc3\xa9");
  EXPECT_EQ(server::ValidUtf8("\xff"
                              "a"),
            "\xef\xbf\xbd"
            "a");                                        // U+FFFD
  EXPECT_EQ(server::ValidUtf8("\xc3"), "\xef\xbf\xbd");  // truncated sequence
  EXPECT_EQ(server::ValidUtf8("\xed\xa0\x80"),
            "\xef\xbf\xbd\xef\xbf\xbd\xef\xbf\xbd");                        // surrogate
  EXPECT_EQ(server::ValidUtf8("\xc0\xaf"), "\xef\xbf\xbd\xef\xbf\xbd");     // overlong '/'
  EXPECT_EQ(server::ValidUtf8("\xf0\x9f\x98\x80", 4), "\xf0\x9f\x98\x80");  // U+1F600
}

// A body that does not parse as the method's request is INVALID_ARGUMENT with a detail, for
// every method (gRPC alone answers UNIMPLEMENTED, as if the method were missing).
TEST_F(ErrorDetailTest, UndecodableRequestBodyIsInvalidArgumentForEveryMethod) {
  grpc::GenericStub generic(grpc::CreateChannel(absl::StrCat("127.0.0.1:", server_->port()),
                                                grpc::InsecureChannelCredentials()));
  const google::protobuf::ServiceDescriptor* service =
      google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(
          v1::FrameTree::service_full_name());
  ASSERT_NE(service, nullptr);
  ASSERT_EQ(service->method_count(), 11);
  for (int i = 0; i < service->method_count(); ++i) {
    const std::string method = service->method(i)->name();
    SCOPED_TRACE(method);
    const std::string garbage = "\x0a\x7f\x01";  // field 1, 127 bytes announced, 1 present
    grpc::Slice slice(garbage);
    grpc::ByteBuffer request(&slice, 1);
    grpc::ByteBuffer response;
    grpc::ClientContext context;
    Authorize(context);
    std::promise<grpc::Status> done;
    generic.UnaryCall(&context, absl::StrCat("/frametree.v1.FrameTree/", method),
                      grpc::StubOptions(), &request, &response,
                      [&done](grpc::Status s) { done.set_value(s); });
    auto future = done.get_future();
    ASSERT_EQ(future.wait_for(std::chrono::seconds(10)), std::future_status::ready);
    const grpc::Status status = future.get();
    EXPECT_EQ(status.error_code(), StatusCode::INVALID_ARGUMENT) << status.error_message();
    EXPECT_NE(status.error_message().find(service->method(i)->input_type()->full_name()),
              std::string::npos)
        << status.error_message();
    EXPECT_EQ(DetailOf(status).field(), "request");
  }
  // A method that does not exist is still UNIMPLEMENTED.
  grpc::ByteBuffer empty_response;
  grpc::ClientContext context;
  Authorize(context);
  grpc::Slice slice(std::string(""));
  grpc::ByteBuffer request(&slice, 1);
  std::promise<grpc::Status> done;
  generic.UnaryCall(&context, "/frametree.v1.FrameTree/NoSuchMethod", grpc::StubOptions(), &request,
                    &empty_response, [&done](grpc::Status s) { done.set_value(s); });
  auto future = done.get_future();
  ASSERT_EQ(future.wait_for(std::chrono::seconds(10)), std::future_status::ready);
  EXPECT_EQ(future.get().error_code(), StatusCode::UNIMPLEMENTED);
}

// Finite inputs whose product is not finite: an error naming where, never a NaN reply.
TEST_F(ErrorDetailTest, ResultsThatOverflowDoubleAreOutOfRange) {
  v1::PutFramesResponse put;
  ASSERT_GRPC_OK_(Put(PutOf({Static("far1", "world", Translation(1.7e308, 0, 0)),
                             Static("far2", "far1", Translation(1.7e308, 0, 0))}),
                      &put));
  {
    grpc::ClientContext context;
    Authorize(context);
    v1::ComposeRequest compose;
    *compose.add_terms()->mutable_transform() = Translation(1.7e308, 0, 0);
    *compose.add_terms()->mutable_transform() = Translation(1.7e308, 0, 0);
    v1::ComposeResponse response;
    const grpc::Status status = tcp_->Compose(&context, compose, &response);
    EXPECT_EQ(status.error_code(), StatusCode::OUT_OF_RANGE) << status.error_message();
    EXPECT_EQ(DetailOf(status).field(), "terms[1]");
  }
  {
    grpc::ClientContext context;
    Authorize(context);
    v1::ApplyRequest apply;
    *apply.mutable_transform()->mutable_transform() = Translation(1.7e308, 0, 0);
    for (double v : {0.0, 0.0, 0.0, 1.7e308, 0.0, 0.0}) apply.add_points(v);
    v1::ApplyResponse response;
    const grpc::Status status = tcp_->Apply(&context, apply, &response);
    EXPECT_EQ(status.error_code(), StatusCode::OUT_OF_RANGE) << status.error_message();
    EXPECT_EQ(DetailOf(status).field(), "points[3]") << response.DebugString();
  }
  {
    // A lookup inside a LookupBatch, and one half-way (world -> far1 is finite).
    grpc::ClientContext context;
    Authorize(context);
    v1::LookupBatchRequest batch;
    *batch.add_lookups() = LookupOf("world", "far2");
    *batch.add_lookups() = LookupOf("world", "far1");
    v1::LookupBatchResponse response;
    ASSERT_GRPC_OK_(tcp_->LookupBatch(&context, batch, &response));
    EXPECT_EQ(response.results(0).error().code(), static_cast<int>(StatusCode::OUT_OF_RANGE));
    // From the source up: X_far1_far2 is finite, X_world_far2 is not: the edge far1.
    EXPECT_EQ(response.results(0).error().edge(), "far1");
    ASSERT_TRUE(response.results(1).has_response());
    EXPECT_EQ(response.results(1).response().transform().translation().x(), 1.7e308);
  }
}

}  // namespace
}  // namespace frametree::testing
