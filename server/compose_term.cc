#include "server/compose_term.h"

#include "absl/strings/str_cat.h"
#include "frametree/core/status_macros.h"
#include "server/errors.h"
#include "wire/lookup.h"
#include "wire/run_lookup.h"
#include "wire/transform.h"

namespace frametree::server {

absl::StatusOr<RigidTransform> EvaluateTerm(const Snapshot& snapshot, const v1::ComposeTerm& term,
                                            absl::string_view field) {
  RigidTransform X = RigidTransform::Identity();
  switch (term.term_case()) {
    case v1::ComposeTerm::kTransform: {
      FRAMETREE_ASSIGN_OR_RETURN(
          X, wire::FromProto(term.transform(), absl::StrCat(field, ".transform")));
      break;
    }
    case v1::ComposeTerm::kLookup: {
      FRAMETREE_ASSIGN_OR_RETURN(wire::LookupSpec spec,
                                 wire::FromProto(term.lookup(), absl::StrCat(field, ".lookup")));
      FRAMETREE_ASSIGN_OR_RETURN(LookupResult result, RunLookup(snapshot, spec));
      X = result.X_TS;
      break;
    }
    case v1::ComposeTerm::TERM_NOT_SET:
      return InvalidField(field, "", "unset: give transform or lookup");
  }
  return term.invert() ? X.Inverse() : X;
}

}  // namespace frametree::server
