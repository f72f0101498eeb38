// What the gateway writes as JSON: a Foxglove FrameTransform of one edge, a frame as the page
// shows it, a transform as the page's readout shows it (the CLI's `lookup --json` form), the
// mirror's status, and an error.
#ifndef FRAMETREE_WEB_GATEWAY_JSON_OUT_H_
#define FRAMETREE_WEB_GATEWAY_JSON_OUT_H_

#include <nlohmann/json.hpp>
#include <string>

#include "absl/status/status.h"
#include "client/client.h"
#include "client/mirror.h"
#include "frametree/core/rigid_transform.h"

namespace frametree::web {

// The JSON Schema of foxglove.FrameTransforms as the /tf channel encodes it: rotation
// quaternions with named fields x, y, z, w (Foxglove's order of declaration; read by name).
const std::string& FrameTransformsJsonSchema();

// One foxglove.FrameTransform: X_PC of edge parent -> child at `stamp_ns`.
nlohmann::json FoxgloveTransform(const std::string& parent, const std::string& child,
                                 TimeNs stamp_ns, const RigidTransform& X_PC);

// A frame for the page: name, parent, kind, authority, revision, samples, stamps, rate.
nlohmann::json PageFrame(const FrameInfo& frame);

// X_AB as `frametree lookup --json` prints it (translation, quaternion {w,x,y,z}, rpy, ...).
nlohmann::json TransformReadout(const RigidTransform& X_AB);

nlohmann::json StatusJson(const MirrorStatus& status);
nlohmann::json ErrorJson(const absl::Status& status);

}  // namespace frametree::web

#endif  // FRAMETREE_WEB_GATEWAY_JSON_OUT_H_
