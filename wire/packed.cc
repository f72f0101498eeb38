#include "wire/packed.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "wire/error_detail.h"
#include "wire/transform.h"

namespace frametree::wire {

absl::Status CheckTriples(const PackedDoubles& values, absl::string_view field) {
  if (values.size() % 3 == 0) return absl::OkStatus();
  return InvalidField(
      field, "", absl::StrCat("packed x,y,z triples expected, got ", values.size(), " numbers"));
}

absl::Status CheckFinite(const PackedDoubles& values, absl::string_view field) {
  for (int i = 0; i < values.size(); ++i) {
    if (!std::isfinite(values[i])) {
      return InvalidField(absl::StrCat(field, "[", i, "]"), "", "not finite");
    }
  }
  return absl::OkStatus();
}

absl::Status CheckApplyArrays(const v1::ApplyRequest& request) {
  if (absl::Status s = CheckTriples(request.points(), "points"); !s.ok()) return s;
  if (absl::Status s = CheckTriples(request.vectors(), "vectors"); !s.ok()) return s;
  if (absl::Status s = CheckFinite(request.points(), "points"); !s.ok()) return s;
  return CheckFinite(request.vectors(), "vectors");
}

absl::StatusOr<std::vector<RigidTransform>> PosesFromProto(const v1::ApplyRequest& request) {
  std::vector<RigidTransform> poses;
  poses.reserve(request.poses_size());
  for (int i = 0; i < request.poses_size(); ++i) {
    absl::StatusOr<RigidTransform> X_BC =
        FromProto(request.poses(i), absl::StrCat("poses[", i, "]"));
    if (!X_BC.ok()) return X_BC.status();
    poses.push_back(*X_BC);
  }
  return poses;
}

void AppendTriples(const std::vector<Vector3>& vectors, PackedDoubles* out) {
  out->Reserve(out->size() + 3 * static_cast<int>(vectors.size()));
  for (const Vector3& v : vectors) {
    out->Add(v.x);
    out->Add(v.y);
    out->Add(v.z);
  }
}

std::vector<Vector3> Triples(const PackedDoubles& values) {
  std::vector<Vector3> out;
  out.reserve(values.size() / 3);
  for (int i = 0; i + 2 < values.size(); i += 3) {
    out.emplace_back(values[i], values[i + 1], values[i + 2]);
  }
  return out;
}

}  // namespace frametree::wire
