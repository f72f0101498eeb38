// libFuzzer target: request decoding and validation at the server's edge, then the core.
// The first byte picks the request type; the rest is parsed as that Protobuf message, run
// through the wire conversions (wire/) and, when valid, through the frame tree.
// Invariants checked: no crash or sanitizer report; a rejected write leaves the revision as it
// was; an accepted write advances it by exactly one. The response side: every error, as the
// server sends it (write errors in wire terms, then grpc::Status with its google.rpc.Status
// details), parses back: the details decode to one ErrorDetail with the same code, and every
// string in it, and the message, is valid UTF-8; a successful lookup's reply round-trips.
#include <cstdint>
#include <cstdlib>
#include <memory>

#include "frametree/core/frame_tree.h"
#include "frametree/v1/frametree.pb.h"
#include "google/rpc/status.pb.h"
#include "server/errors.h"
#include "server/write_errors.h"
#include "wire/lookup.h"
#include "wire/run_lookup.h"
#include "wire/write_batch.h"

namespace {

using frametree::FrameTree;
using frametree::FrameTreeOptions;

std::unique_ptr<FrameTree> MakeTree() {
  FrameTreeOptions options;
  options.clock = [] { return int64_t{1'700'000'000'000'000'000}; };
  options.retained_revisions = 4;
  auto tree = std::make_unique<FrameTree>(options);
  frametree::v1::PutFramesRequest seed;
  auto* root = seed.add_operations()->mutable_upsert();
  root->set_name("world");
  auto* arm = seed.add_operations()->mutable_upsert();
  arm->set_name("arm");
  arm->set_parent("world");
  arm->set_kind(frametree::v1::FRAME_KIND_DYNAMIC);
  for (int i = 0; i < 3; ++i) {
    auto* s = arm->add_samples();
    s->mutable_stamp()->set_seconds(1'700'000'000 + i);
    auto* rt = s->mutable_pose()->mutable_rotation_translation();
    rt->mutable_rotation()->set_w(1);
    rt->mutable_translation()->set_x(i);
  }
  auto batch = frametree::wire::FromProto(seed, frametree::wire::RequestLimits{});
  if (!batch.ok() || !tree->Commit(*std::move(batch)).ok()) std::abort();
  return tree;
}

bool Utf8(const std::string& s) { return frametree::server::ValidUtf8(s, s.size()) == s; }

// The error as the client receives it must parse, with valid UTF-8 everywhere.
void CheckErrorReply(const absl::Status& status) {
  if (status.ok()) return;
  const grpc::Status sent = frametree::server::ToGrpcStatus(status);
  if (static_cast<int>(sent.error_code()) != static_cast<int>(status.code())) std::abort();
  if (!Utf8(sent.error_message())) std::abort();
  google::rpc::Status rpc;
  if (!rpc.ParseFromString(sent.error_details()) || rpc.details_size() != 1) std::abort();
  frametree::v1::ErrorDetail detail;
  if (!rpc.details(0).UnpackTo(&detail)) std::abort();
  if (detail.code() != static_cast<int>(status.code()) || rpc.code() != detail.code()) std::abort();
  for (const std::string* s :
       {&rpc.message(), &detail.message(), &detail.frame(), &detail.edge(), &detail.field()}) {
    if (!Utf8(*s)) std::abort();
  }
  // What a LookupBatch entry or a watch event carries.
  frametree::v1::LookupResult entry;
  *entry.mutable_error() = frametree::server::DetailOf(status);
  frametree::v1::LookupResult parsed;
  if (!parsed.ParseFromString(entry.SerializeAsString())) std::abort();
}

bool AnyName(absl::string_view) { return true; }

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  static FrameTree* tree = MakeTree().release();
  const frametree::wire::RequestLimits limits{.max_batch_operations = 64,
                                              .max_samples_per_frame_op = 64,
                                              .max_lookups_per_batch = 64,
                                              .max_compose_terms = 64};
  const uint8_t kind = data[0] % 3;
  const char* bytes = reinterpret_cast<const char*>(data + 1);
  const int n = static_cast<int>(size - 1);
  if (kind == 0) {
    frametree::v1::PutFramesRequest request;
    if (!request.ParseFromArray(bytes, n)) return 0;
    std::vector<frametree::wire::UnsetFields> unset;
    auto batch = frametree::wire::FromProto(request, limits, &unset);
    if (!batch.ok()) {
      CheckErrorReply(batch.status());
      return 0;
    }
    frametree::wire::ResolveUnset(*tree->snapshot(), tree->options().default_history, unset,
                                  *batch);
    const int64_t before = tree->revision();
    frametree::ErrorDetail refused;
    auto event = tree->Commit(*std::move(batch), &refused);
    if (tree->revision() != before + (event.ok() ? 1 : 0)) std::abort();
    CheckErrorReply(frametree::server::WireWriteError(event.status(), refused, request, AnyName));
  } else if (kind == 1) {
    frametree::v1::DeleteFramesRequest request;
    if (!request.ParseFromArray(bytes, n)) return 0;
    auto batch = frametree::wire::FromProto(request, limits);
    if (!batch.ok()) {
      CheckErrorReply(batch.status());
      return 0;
    }
    const int64_t before = tree->revision();
    frametree::ErrorDetail refused;
    auto event = tree->Commit(*std::move(batch), &refused);
    if (tree->revision() != before + (event.ok() ? 1 : 0)) std::abort();
    CheckErrorReply(frametree::server::WireWriteError(event.status(), refused, request, AnyName));
  } else {
    frametree::v1::LookupRequest request;
    if (!request.ParseFromArray(bytes, n)) return 0;
    auto spec = frametree::wire::FromProto(request, "lookups[0]");
    if (!spec.ok()) {
      CheckErrorReply(spec.status());
      return 0;
    }
    auto result = frametree::server::RunLookup(*tree->snapshot(), *spec);
    CheckErrorReply(result.status());
    if (result.ok()) {
      frametree::v1::LookupResponse response;
      frametree::wire::ToProto(*result, &response);
      frametree::v1::LookupResponse parsed;
      if (!parsed.ParseFromString(response.SerializeAsString())) std::abort();
    }
  }
  return 0;
}
