// libFuzzer target: request decoding and validation at the server's edge, then the core.
// The first byte picks the request type; the rest is parsed as that Protobuf message, run
// through the server's conversions (server/convert.h) and, when valid, through the frame tree.
// Invariants checked: no crash or sanitizer report; a rejected write leaves the revision as it
// was; an accepted write advances it by exactly one.
#include <cstdint>
#include <cstdlib>
#include <memory>

#include "frametree/core/frame_tree.h"
#include "frametree/v1/frametree.pb.h"
#include "server/convert.h"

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
  auto batch = frametree::server::FromProto(seed, frametree::server::RequestLimits{});
  if (!batch.ok() || !tree->Commit(*std::move(batch)).ok()) std::abort();
  return tree;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  static FrameTree* tree = MakeTree().release();
  const frametree::server::RequestLimits limits{.max_batch_operations = 64,
                                                .max_samples_per_frame_op = 64,
                                                .max_lookups_per_batch = 64,
                                                .max_compose_terms = 64};
  const uint8_t kind = data[0] % 3;
  const char* bytes = reinterpret_cast<const char*>(data + 1);
  const int n = static_cast<int>(size - 1);
  if (kind == 0) {
    frametree::v1::PutFramesRequest request;
    if (!request.ParseFromArray(bytes, n)) return 0;
    auto batch = frametree::server::FromProto(request, limits);
    if (!batch.ok()) return 0;
    const int64_t before = tree->revision();
    auto event = tree->Commit(*std::move(batch));
    if (tree->revision() != before + (event.ok() ? 1 : 0)) std::abort();
  } else if (kind == 1) {
    frametree::v1::DeleteFramesRequest request;
    if (!request.ParseFromArray(bytes, n)) return 0;
    auto batch = frametree::server::FromProto(request, limits);
    if (!batch.ok()) return 0;
    const int64_t before = tree->revision();
    auto event = tree->Commit(*std::move(batch));
    if (tree->revision() != before + (event.ok() ? 1 : 0)) std::abort();
  } else {
    frametree::v1::LookupRequest request;
    if (!request.ParseFromArray(bytes, n)) return 0;
    auto spec = frametree::server::FromProto(request, "");
    if (!spec.ok()) return 0;
    auto result = frametree::server::RunLookup(*tree->snapshot(), *spec);
    if (result.ok()) {
      frametree::v1::LookupResponse response;
      frametree::server::ToProto(*result, &response);
    }
  }
  return 0;
}
