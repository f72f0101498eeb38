#include "bench/load/chain.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "bench/load/calls.h"

namespace frametree::load {
namespace {

void SetIdentity(ft::TransformInput* pose, double x, double y, double z) {
  auto* rt = pose->mutable_rotation_translation();
  rt->mutable_rotation()->set_w(1);
  rt->mutable_translation()->set_x(x);
  rt->mutable_translation()->set_y(y);
  rt->mutable_translation()->set_z(z);
}

}  // namespace

std::string Link(int i) { return absl::StrCat("link_", i); }

void AddSampleUpsert(ft::PutFramesRequest* request, const std::string& name,
                     const std::string& parent, double x) {
  ft::UpsertFrame* up = request->add_operations()->mutable_upsert();
  up->set_name(name);
  up->set_parent(parent);
  up->set_kind(ft::FRAME_KIND_DYNAMIC);
  ft::Sample* s = up->add_samples();
  // A small rotation about z, so that composition does real work.
  auto* rt = s->mutable_pose()->mutable_rotation_translation();
  const double half = 0.05 + 1e-6 * x;
  rt->mutable_rotation()->set_w(std::cos(half));
  rt->mutable_rotation()->set_z(std::sin(half));
  rt->mutable_translation()->set_x(x);
  rt->mutable_translation()->set_y(0.1);
  rt->mutable_translation()->set_z(0.2);
}

void SetUpTree(ft::FrameTree::Stub* stub) {
  ft::PutFramesRequest request;
  ft::UpsertFrame* world = request.add_operations()->mutable_upsert();
  world->set_name("world");
  world->set_kind(ft::FRAME_KIND_STATIC);
  SetIdentity(world->mutable_pose(), 0, 0, 0);
  for (int i = 1; i <= kChainDepth; ++i) {
    AddSampleUpsert(&request, Link(i), i == 1 ? "world" : Link(i - 1), 0.5 * i);
  }
  PutOrDie(stub, request);
}

ft::LookupRequest ChainLookup(int source, int target) {
  ft::LookupRequest r;
  r.set_target_frame(target == 0 ? "world" : Link(target));
  r.set_source_frame(Link(source));
  r.set_mode(ft::TIME_MODE_LATEST);
  return r;
}

}  // namespace frametree::load
