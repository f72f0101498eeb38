#include "bench/load/scale_tree.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "bench/load/chain.h"

namespace frametree::load {
namespace {

namespace ft = frametree::v1;

void AddStatic(ft::PutFramesRequest* request, const std::string& name, const std::string& parent,
               double x, double y) {
  ft::UpsertFrame* up = request->add_operations()->mutable_upsert();
  up->set_name(name);
  if (!parent.empty()) up->set_parent(parent);
  up->set_kind(ft::FRAME_KIND_STATIC);
  auto* rt = up->mutable_pose()->mutable_rotation_translation();
  rt->mutable_rotation()->set_w(1);
  rt->mutable_translation()->set_x(x);
  rt->mutable_translation()->set_y(y);
  rt->mutable_translation()->set_z(0.1);
}

std::string GroupName(int64_t g) { return absl::StrCat("g", g); }

}  // namespace

ScaleTree::ScaleTree(int64_t frames)
    : frames_(frames),
      groups_(std::max<int64_t>(1, frames / 100)),
      leaves_(frames - 2 - groups_),
      per_group_(leaves_ / groups_),
      groups_with_one_more_(leaves_ % groups_) {}

void ScaleTree::LeafPlace(int64_t k, int64_t* group, int64_t* index) const {
  const int64_t in_bigger = groups_with_one_more_ * (per_group_ + 1);
  if (k < in_bigger) {
    *group = k / (per_group_ + 1);
    *index = k % (per_group_ + 1);
  } else {
    *group = groups_with_one_more_ + (k - in_bigger) / per_group_;
    *index = (k - in_bigger) % per_group_;
  }
}

void ScaleTree::AddUpserts(int64_t first, int64_t last, ft::PutFramesRequest* request) const {
  for (int64_t i = first; i < last; ++i) {
    if (i == 0) {
      AddStatic(request, "world", "", 0, 0);
    } else if (i == 1) {
      AddSampleUpsert(request, kProbe, "world", 0);
    } else if (i < 2 + groups_) {
      const int64_t g = i - 2;
      AddStatic(request, GroupName(g), "world", static_cast<double>(g % 100),
                static_cast<double>(g / 100));
    } else {
      int64_t g = 0, j = 0;
      LeafPlace(i - 2 - groups_, &g, &j);
      AddStatic(request, absl::StrCat(GroupName(g), "_l", j), GroupName(g), 0.01 * j, 0);
    }
  }
}

std::string ScaleTree::LeafName(int64_t i) const {
  int64_t g = 0, j = 0;
  LeafPlace((i * 7919 + 13) % leaves_, &g, &j);
  return absl::StrCat(GroupName(g), "_l", j);
}

}  // namespace frametree::load
