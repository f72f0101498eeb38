#include "web/gateway/json_out.h"

#include <string>

#include "absl/time/time.h"
#include "client/cli_format.h"

namespace frametree::web {

using nlohmann::json;

const std::string& FrameTransformsJsonSchema() {
  static const std::string* schema = [] {
    const json time = {
        {"type", "object"},
        {"properties", {{"sec", {{"type", "integer"}}}, {"nsec", {{"type", "integer"}}}}}};
    const json number = {{"type", "number"}};
    const json vector3 = {{"type", "object"},
                          {"properties", {{"x", number}, {"y", number}, {"z", number}}}};
    const json quaternion = {
        {"type", "object"},
        {"properties", {{"x", number}, {"y", number}, {"z", number}, {"w", number}}}};
    const json transform = {{"type", "object"},
                            {"properties",
                             {{"timestamp", time},
                              {"parent_frame_id", {{"type", "string"}}},
                              {"child_frame_id", {{"type", "string"}}},
                              {"translation", vector3},
                              {"rotation", quaternion}}}};
    const json schema = {
        {"title", "foxglove.FrameTransforms"},
        {"description", "X_parent_child of every edge that changed, rotation named x, y, z, w"},
        {"type", "object"},
        {"properties", {{"transforms", {{"type", "array"}, {"items", transform}}}}}};
    return new std::string(schema.dump());
  }();
  return *schema;
}

json FoxgloveTransform(const std::string& parent, const std::string& child, TimeNs stamp_ns,
                       const RigidTransform& X_PC_in) {
  const RigidTransform X_PC = X_PC_in.Canonicalized();
  const Quaternion r = X_PC.rotation();
  const Vector3 t = X_PC.translation();
  // Foxglove's Time: seconds and nanoseconds, both non-negative for stamps after the epoch.
  TimeNs sec = stamp_ns / 1'000'000'000, nsec = stamp_ns % 1'000'000'000;
  if (nsec < 0) {
    nsec += 1'000'000'000;
    --sec;
  }
  return {{"timestamp", {{"sec", sec}, {"nsec", nsec}}},
          {"parent_frame_id", parent},
          {"child_frame_id", child},
          {"translation", {{"x", t.x}, {"y", t.y}, {"z", t.z}}},
          {"rotation", {{"x", r.x()}, {"y", r.y()}, {"z", r.z()}, {"w", r.w()}}}};
}

json PageFrame(const FrameInfo& f) {
  json j;
  j["name"] = f.name;
  j["parent"] = f.parent;
  j["kind"] = cli::KindName(f.kind);
  j["authority"] = f.authority;
  j["revision"] = f.modified_revision;
  j["depth"] = f.depth;
  j["samples"] = f.sample_count;
  j["newest_ns"] = f.newest_stamp_ns ? json(*f.newest_stamp_ns) : json();
  j["oldest_ns"] = f.oldest_stamp_ns ? json(*f.oldest_stamp_ns) : json();
  // The mean rate over the retained history: (samples - 1) / its span.
  if (f.newest_stamp_ns && f.oldest_stamp_ns && f.sample_count > 1 &&
      *f.newest_stamp_ns > *f.oldest_stamp_ns) {
    j["rate_hz"] = static_cast<double>(f.sample_count - 1) * 1e9 /
                   static_cast<double>(*f.newest_stamp_ns - *f.oldest_stamp_ns);
  } else {
    j["rate_hz"] = nullptr;
  }
  return j;
}

json TransformReadout(const RigidTransform& X_AB) { return cli::TransformJson(X_AB, false); }

json StatusJson(const MirrorStatus& s) {
  json j;
  j["state"] = MirrorStateName(s.state);
  j["revision"] = s.revision;
  j["server_revision"] = s.server_revision;
  j["behind"] = s.behind;
  j["age_s"] = s.age == absl::InfiniteDuration() ? json() : json(absl::ToDoubleSeconds(s.age));
  j["frames"] = s.frames;
  j["resyncs"] = s.resyncs;
  j["reconnects"] = s.reconnects;
  j["incarnation"] = s.incarnation;
  j["last_error"] = s.last_error.ok() ? json() : ErrorJson(s.last_error);
  return j;
}

json ErrorJson(const absl::Status& status) {
  return {{"code", StatusCodeName(status.code())}, {"message", std::string(status.message())}};
}

}  // namespace frametree::web
