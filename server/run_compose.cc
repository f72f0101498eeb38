#include "server/run_compose.h"

#include "absl/strings/str_cat.h"
#include "server/compose_term.h"
#include "server/errors.h"
#include "server/request_auth.h"
#include "wire/overflow.h"
#include "wire/transform.h"

namespace frametree::server {

absl::Status CheckCompose(const Caller& caller, const v1::ComposeRequest& request,
                          const wire::RequestLimits& limits) {
  if (request.terms_size() == 0) return InvalidField("terms", "", "empty: nothing to compose");
  if (request.terms_size() > limits.max_compose_terms) {
    return TooManyEntries("terms", request.terms_size(), limits.max_compose_terms);
  }
  for (int i = 0; i < request.terms_size(); ++i) {
    if (absl::Status s = CheckTerm(caller, request.terms(i), absl::StrCat("terms[", i, "]"));
        !s.ok()) {
      return s;
    }
  }
  return absl::OkStatus();
}

absl::Status RunCompose(const Snapshot& snapshot, const Caller& caller,
                        const v1::ComposeRequest& request, v1::ComposeResponse* response) {
  RigidTransform X = RigidTransform::Identity();
  for (int i = 0; i < request.terms_size(); ++i) {
    absl::StatusOr<RigidTransform> term =
        EvaluateTerm(snapshot, request.terms(i), absl::StrCat("terms[", i, "]"));
    if (!term.ok()) return RedactError(caller, term.status());
    X = X * *term;
    if (!IsFinite(X)) {
      return ResultOverflow(absl::StrCat("terms[", i, "]"), "the product up to this term");
    }
  }
  wire::ToProto(X.Normalized(), response->mutable_transform());
  response->set_revision(snapshot.revision());
  return absl::OkStatus();
}

}  // namespace frametree::server
