// The transform a Compose or Apply term stands for: a literal transform or a lookup on the
// snapshot, inverted when the term asks.
#ifndef FRAMETREE_SERVER_COMPOSE_TERM_H_
#define FRAMETREE_SERVER_COMPOSE_TERM_H_

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/rigid_transform.h"
#include "frametree/v1/frametree.pb.h"

namespace frametree::server {

// X of `term` (request field `field`); its errors name the field and, for a lookup, its frames.
absl::StatusOr<RigidTransform> EvaluateTerm(const Snapshot& snapshot, const v1::ComposeTerm& term,
                                            absl::string_view field);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_COMPOSE_TERM_H_
