#include "server/run_apply.h"

#include <cmath>
#include <tuple>
#include <vector>

#include "absl/strings/str_cat.h"
#include "frametree/core/packed_points.h"
#include "frametree/core/status_macros.h"
#include "server/compose_term.h"
#include "server/errors.h"
#include "server/request_auth.h"
#include "wire/overflow.h"
#include "wire/packed.h"
#include "wire/transform.h"

namespace frametree::server {
namespace {

// X_AB applied to the request's points, vectors and poses, into the response; OUT_OF_RANGE
// naming the first result that overflows double.
absl::Status ApplyTo(const RigidTransform& X_AB, const v1::ApplyRequest& request,
                     const std::vector<RigidTransform>& poses_B, v1::ApplyResponse* response) {
  response->mutable_points()->Resize(request.points_size(), 0.0);
  TransformPackedPoints(
      X_AB, absl::MakeConstSpan(request.points().data(), request.points_size()),
      absl::MakeSpan(response->mutable_points()->mutable_data(), response->points_size()));
  response->mutable_vectors()->Resize(request.vectors_size(), 0.0);
  RotatePackedVectors(
      X_AB, absl::MakeConstSpan(request.vectors().data(), request.vectors_size()),
      absl::MakeSpan(response->mutable_vectors()->mutable_data(), response->vectors_size()));
  for (const auto& [values, name, what] :
       {std::tuple{&response->points(), "points", "X_AB applied to the point"},
        std::tuple{&response->vectors(), "vectors", "R_AB applied to the vector"}}) {
    for (int i = 0; i < values->size(); ++i) {
      if (!std::isfinite((*values)[i]))
        return ResultOverflow(absl::StrCat(name, "[", i, "]"), what);
    }
  }
  for (size_t i = 0; i < poses_B.size(); ++i) {
    const RigidTransform X_AC = X_AB * poses_B[i];
    if (!IsFinite(X_AC)) return ResultOverflow(absl::StrCat("poses[", i, "]"), "X_AB * X_BC");
    wire::ToProto(X_AC, response->add_poses());
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status CheckApply(const Caller& caller, const v1::ApplyRequest& request) {
  if (!request.has_transform()) return InvalidField("transform", "", "required");
  FRAMETREE_RETURN_IF_ERROR(CheckTerm(caller, request.transform(), "transform"));
  return wire::CheckApplyArrays(request);
}

absl::Status RunApply(const Snapshot& snapshot, const Caller& caller,
                      const v1::ApplyRequest& request, v1::ApplyResponse* response) {
  absl::StatusOr<RigidTransform> term = EvaluateTerm(snapshot, request.transform(), "transform");
  if (!term.ok()) return RedactError(caller, term.status());
  const RigidTransform X_AB = *term;
  FRAMETREE_ASSIGN_OR_RETURN(const std::vector<RigidTransform> poses,
                             wire::PosesFromProto(request));
  FRAMETREE_RETURN_IF_ERROR(ApplyTo(X_AB, request, poses, response));
  wire::ToProto(X_AB, response->mutable_transform());
  response->set_revision(snapshot.revision());
  return absl::OkStatus();
}

}  // namespace frametree::server
