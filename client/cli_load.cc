#include "client/cli_load.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "absl/flags/flag.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "client/cli_commands.h"
#include "client/cli_common.h"
#include "client/cli_flags.h"
#include "client/cli_format.h"
#include "client/client.h"
#include "client/exit_codes.h"

namespace frametree::cli {
namespace {

using nlohmann::json;

absl::Status Bad(absl::string_view where, absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat(where, ": ", what));
}

// YAML -> JSON with every scalar as a string (numbers are read from their text, exactly as
// written, by the readers below). yaml-cpp reports syntax errors by exception: caught here, at
// the library's boundary, and turned into a status.
absl::StatusOr<json> YamlToJson(const YAML::Node& node) {
  switch (node.Type()) {
    case YAML::NodeType::Null:
    case YAML::NodeType::Undefined:
      return json();
    case YAML::NodeType::Scalar:
      return json(node.Scalar());
    case YAML::NodeType::Sequence: {
      json out = json::array();
      for (const YAML::Node& item : node) {
        absl::StatusOr<json> j = YamlToJson(item);
        if (!j.ok()) return j.status();
        out.push_back(*std::move(j));
      }
      return out;
    }
    case YAML::NodeType::Map: {
      json out = json::object();
      for (const auto& kv : node) {
        if (!kv.first.IsScalar()) return absl::InvalidArgumentError("a YAML key is not a string");
        absl::StatusOr<json> j = YamlToJson(kv.second);
        if (!j.ok()) return j.status();
        out[kv.first.Scalar()] = *std::move(j);
      }
      return out;
    }
  }
  return json();
}

absl::StatusOr<json> ParseYaml(const std::string& text) {
  try {
    return YamlToJson(YAML::Load(text));
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("YAML: ", e.what()));
  }
}

absl::StatusOr<double> Number(const json& j, const std::string& where) {
  if (j.is_number()) return j.get<double>();
  if (j.is_string()) return ParseDouble(j.get<std::string>(), where);
  return Bad(where, "expected a number");
}

absl::StatusOr<std::vector<double>> Numbers(const json& j, size_t n, const std::string& where) {
  if (!j.is_array() || j.size() != n) {
    return Bad(where, absl::StrCat("expected a list of ", n, " numbers"));
  }
  std::vector<double> out;
  for (size_t i = 0; i < n; ++i) {
    absl::StatusOr<double> v = Number(j[i], absl::StrCat(where, "[", i, "]"));
    if (!v.ok()) return v.status();
    out.push_back(*v);
  }
  return out;
}

absl::StatusOr<std::string> String(const json& j, const std::string& where) {
  if (!j.is_string()) return Bad(where, "expected a string");
  return j.get<std::string>();
}

// Seconds as a number or a string ("0.5"), into nanoseconds.
absl::StatusOr<TimeNs> Seconds(const json& j, const std::string& where) {
  absl::StatusOr<double> s = Number(j, where);
  if (!s.ok()) return s.status();
  if (*s < 0 || *s > 9e9) return Bad(where, "out of range");
  return static_cast<TimeNs>(std::llround(*s * 1e9));
}

absl::StatusOr<TimeNs> Stamp(const json& j, const std::string& where) {
  if (j.is_string()) return ParseTime(j.get<std::string>(), where);
  if (j.is_number()) return ParseTime(j.dump(), where);
  return Bad(where, "expected a time (RFC 3339 string or seconds since the epoch)");
}

const std::set<std::string>& PoseKeys() {
  static const auto* keys =
      new std::set<std::string>{"translation", "quaternion", "rpy", "rpy_deg", "axis_angle"};
  return *keys;
}

// X_PC from the pose keys of `j` (translation default 0, rotation default identity).
absl::StatusOr<RigidTransform> Pose(const json& j, const std::string& where) {
  Vector3 t;
  if (j.contains("translation")) {
    absl::StatusOr<std::vector<double>> v =
        Numbers(j["translation"], 3, absl::StrCat(where, ".translation"));
    if (!v.ok()) return v.status();
    t = Vector3((*v)[0], (*v)[1], (*v)[2]);
  }
  const int forms = j.contains("quaternion") + j.contains("rpy") + j.contains("rpy_deg") +
                    j.contains("axis_angle");
  if (forms > 1) return Bad(where, "give at most one of quaternion, rpy, rpy_deg, axis_angle");
  Quaternion r = Quaternion::Identity();
  if (j.contains("quaternion")) {
    const json& q = j["quaternion"];
    const std::string w = absl::StrCat(where, ".quaternion");
    if (!q.is_object()) return Bad(w, "expected {w: .., x: .., y: .., z: ..} (named components)");
    double c[4];
    const char* names[4] = {"w", "x", "y", "z"};
    for (int i = 0; i < 4; ++i) {
      if (!q.contains(names[i])) return Bad(w, absl::StrCat("missing '", names[i], "'"));
      absl::StatusOr<double> v = Number(q[names[i]], absl::StrCat(w, ".", names[i]));
      if (!v.ok()) return v.status();
      c[i] = *v;
    }
    r = Quaternion(c[0], c[1], c[2], c[3]);
    if (std::abs(r.Norm() - 1.0) > RigidTransform::kUnitNormTolerance) {
      return Bad(w, absl::StrCat("|q| = ", r.Norm(), " is not 1"));
    }
    r = r.Normalized();
  } else if (j.contains("rpy") || j.contains("rpy_deg")) {
    const bool deg = j.contains("rpy_deg");
    const std::string key = deg ? "rpy_deg" : "rpy";
    absl::StatusOr<std::vector<double>> v = Numbers(j[key], 3, absl::StrCat(where, ".", key));
    if (!v.ok()) return v.status();
    const double unit = deg ? M_PI / 180.0 : 1.0;
    r = Quaternion::FromRollPitchYaw((*v)[0] * unit, (*v)[1] * unit, (*v)[2] * unit);
  } else if (j.contains("axis_angle")) {
    const json& a = j["axis_angle"];
    const std::string w = absl::StrCat(where, ".axis_angle");
    if (!a.is_object() || !a.contains("axis") || (a.contains("angle") == a.contains("angle_deg"))) {
      return Bad(w, "expected {axis: [x, y, z], angle: RAD} or {axis: [..], angle_deg: DEG}");
    }
    absl::StatusOr<std::vector<double>> axis = Numbers(a["axis"], 3, absl::StrCat(w, ".axis"));
    if (!axis.ok()) return axis.status();
    const Vector3 u((*axis)[0], (*axis)[1], (*axis)[2]);
    if (u.Norm() == 0) return Bad(w, "the axis must not be zero");
    const bool deg = a.contains("angle_deg");
    absl::StatusOr<double> angle = Number(a[deg ? "angle_deg" : "angle"], w);
    if (!angle.ok()) return angle.status();
    r = Quaternion::FromAxisAngle(u.Normalized(), *angle * (deg ? M_PI / 180.0 : 1.0));
  }
  return RigidTransform::FromRotationTranslation(r, t);
}

bool HasPoseKey(const json& j) {
  for (const std::string& key : PoseKeys()) {
    if (j.contains(key)) return true;
  }
  return false;
}

absl::StatusOr<PutFrame> Frame(const json& j, const std::string& where) {
  static const auto* known = new std::set<std::string>{
      "name",       "parent", "kind",    "translation", "quaternion",     "rpy",        "rpy_deg",
      "axis_angle", "stamp",  "samples", "ttl",         "history_window", "max_samples"};
  if (!j.is_object()) return Bad(where, "expected a mapping with at least `name`");
  for (const auto& [key, value] : j.items()) {
    if (!known->contains(key)) return Bad(where, absl::StrCat("unknown key '", key, "'"));
  }
  PutFrame put;
  if (!j.contains("name")) return Bad(where, "`name` is required");
  absl::StatusOr<std::string> name = String(j["name"], absl::StrCat(where, ".name"));
  if (!name.ok()) return name.status();
  put.name = *name;
  if (j.contains("parent") && !j["parent"].is_null()) {
    absl::StatusOr<std::string> parent = String(j["parent"], absl::StrCat(where, ".parent"));
    if (!parent.ok()) return parent.status();
    put.parent = *parent;
  }
  std::string kind = "static";
  if (j.contains("kind")) {
    absl::StatusOr<std::string> k = String(j["kind"], absl::StrCat(where, ".kind"));
    if (!k.ok()) return k.status();
    kind = *k;
  }
  if (kind == "static") {
    put.kind = FrameKind::kStatic;
    for (const char* key : {"stamp", "samples", "ttl", "history_window", "max_samples"}) {
      if (j.contains(key)) {
        return Bad(absl::StrCat(where, ".", key), "applies to dynamic frames (kind: dynamic)");
      }
    }
    absl::StatusOr<RigidTransform> X_PC = Pose(j, where);
    if (!X_PC.ok()) return X_PC.status();
    put.poses.push_back(PoseInput{std::nullopt, *X_PC});
    return put;
  }
  if (kind != "dynamic") {
    return Bad(absl::StrCat(where, ".kind"), absl::StrCat("'", kind, "': static or dynamic"));
  }
  put.kind = FrameKind::kDynamic;
  if (j.contains("samples")) {
    if (HasPoseKey(j) || j.contains("stamp")) {
      return Bad(where, "give either `samples` or one pose (with `stamp`), not both");
    }
    const json& samples = j["samples"];
    if (!samples.is_array()) return Bad(absl::StrCat(where, ".samples"), "expected a list");
    for (size_t i = 0; i < samples.size(); ++i) {
      const std::string w = absl::StrCat(where, ".samples[", i, "]");
      if (!samples[i].is_object()) return Bad(w, "expected a mapping");
      PoseInput pose;
      absl::StatusOr<RigidTransform> X_PC = Pose(samples[i], w);
      if (!X_PC.ok()) return X_PC.status();
      pose.X_PC = *X_PC;
      if (samples[i].contains("stamp")) {
        absl::StatusOr<TimeNs> stamp = Stamp(samples[i]["stamp"], absl::StrCat(w, ".stamp"));
        if (!stamp.ok()) return stamp.status();
        pose.stamp_ns = *stamp;
      }
      put.poses.push_back(pose);
    }
  } else {
    PoseInput pose;
    absl::StatusOr<RigidTransform> X_PC = Pose(j, where);
    if (!X_PC.ok()) return X_PC.status();
    pose.X_PC = *X_PC;
    if (j.contains("stamp")) {
      absl::StatusOr<TimeNs> stamp = Stamp(j["stamp"], absl::StrCat(where, ".stamp"));
      if (!stamp.ok()) return stamp.status();
      pose.stamp_ns = *stamp;
    }
    put.poses.push_back(pose);
  }
  if (j.contains("ttl")) {
    absl::StatusOr<TimeNs> ttl = Seconds(j["ttl"], absl::StrCat(where, ".ttl"));
    if (!ttl.ok()) return ttl.status();
    put.ttl_ns = *ttl;
  }
  if (j.contains("history_window") || j.contains("max_samples")) {
    HistoryLimits limits;
    if (j.contains("history_window")) {
      absl::StatusOr<TimeNs> w =
          Seconds(j["history_window"], absl::StrCat(where, ".history_window"));
      if (!w.ok()) return w.status();
      limits.window_ns = *w;
    }
    if (j.contains("max_samples")) {
      absl::StatusOr<double> m = Number(j["max_samples"], absl::StrCat(where, ".max_samples"));
      if (!m.ok()) return m.status();
      if (*m < 1 || *m > 1e9 || *m != std::floor(*m)) {
        return Bad(absl::StrCat(where, ".max_samples"), "expected a positive integer");
      }
      limits.max_samples = static_cast<int32_t>(*m);
    }
    put.history = limits;
  }
  return put;
}

}  // namespace

absl::StatusOr<WriteBatch> ParseTreeFile(const std::string& text, bool is_json) {
  json doc;
  if (is_json) {
    doc = json::parse(text, nullptr, /*allow_exceptions=*/false);
    if (doc.is_discarded()) return absl::InvalidArgumentError("JSON: syntax error");
  } else {
    absl::StatusOr<json> parsed = ParseYaml(text);
    if (!parsed.ok()) return parsed.status();
    doc = *std::move(parsed);
  }
  WriteBatch batch;
  json frames;
  if (doc.is_array()) {
    frames = doc;
  } else if (doc.is_object() && doc.contains("frames") && doc["frames"].is_array()) {
    frames = doc["frames"];
    for (const auto& [key, value] : doc.items()) {
      if (key != "frames" && key != "authority") {
        return Bad("file", absl::StrCat("unknown top-level key '", key, "' (frames, authority)"));
      }
    }
    if (doc.contains("authority")) {
      absl::StatusOr<std::string> a = String(doc["authority"], "authority");
      if (!a.ok()) return a.status();
      batch.authority = *a;
    }
  } else {
    return Bad("file", "expected a mapping with `frames: [...]` (or a list of frames)");
  }
  std::vector<PutFrame> puts;
  std::map<std::string, size_t> index;
  for (size_t i = 0; i < frames.size(); ++i) {
    absl::StatusOr<PutFrame> put = Frame(frames[i], absl::StrCat("frames[", i, "]"));
    if (!put.ok()) return put.status();
    if (!index.emplace(put->name, i).second) {
      return Bad(absl::StrCat("frames[", i, "]"),
                 absl::StrCat("frame '", put->name, "' is listed twice"));
    }
    puts.push_back(*std::move(put));
  }
  // Parents first (the server applies a batch in order): a frame goes out once its parent is
  // out, or when its parent is not in the file (it must then exist on the server).
  std::set<std::string> emitted;
  std::vector<bool> done(puts.size(), false);
  for (size_t emitted_count = 0; emitted_count < puts.size();) {
    bool progress = false;
    for (size_t i = 0; i < puts.size(); ++i) {
      if (done[i]) continue;
      const std::string& parent = puts[i].parent;
      if (parent.empty() || !index.contains(parent) || emitted.contains(parent)) {
        emitted.insert(puts[i].name);
        batch.ops.push_back(puts[i]);
        done[i] = true;
        ++emitted_count;
        progress = true;
      }
    }
    if (!progress) return Bad("frames", "the parents form a cycle");
  }
  return batch;
}

absl::StatusOr<WriteBatch> LoadTreeFile(const std::string& path) {
  std::stringstream text;
  if (path == "-") {
    text << std::cin.rdbuf();
  } else {
    std::ifstream in(path);
    if (!in) return absl::NotFoundError(absl::StrCat("cannot read '", path, "'"));
    text << in.rdbuf();
  }
  return ParseTreeFile(text.str(), absl::EndsWith(path, ".json"));
}

int Load(const std::vector<std::string>& args) {
  if (args.size() != 1) return Usage("load FILE.yaml|FILE.json|-");
  absl::StatusOr<WriteBatch> batch = LoadTreeFile(args[0]);
  if (!batch.ok()) return Fail(batch.status());
  if (batch->ops.empty()) return Fail(absl::InvalidArgumentError("the file lists no frame"));
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<WriteResult> result = (*client)->PutFrames(*batch);
  if (!result.ok()) return Fail(result.status());
  if (absl::GetFlag(FLAGS_json)) {
    PrintJson({{"frames", batch->ops.size()}, {"revision", result->revision}});
  } else {
    std::printf("loaded %zu frames: revision %lld\n", batch->ops.size(),
                static_cast<long long>(result->revision));
  }
  return client::kExitOk;
}

}  // namespace frametree::cli
