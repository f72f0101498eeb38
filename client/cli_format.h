// The CLI's parsing of arguments (numbers, vectors, rotations, times) and its output formats:
// human-readable text (stable, used by the golden tests) and JSON (nlohmann::json).
#ifndef FRAMETREE_CLIENT_CLI_FORMAT_H_
#define FRAMETREE_CLIENT_CLI_FORMAT_H_

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "client/client.h"
#include "frametree/core/quaternion.h"
#include "frametree/core/rigid_transform.h"
#include "frametree/core/vector3.h"

namespace frametree::cli {

// ---- parsing

// A finite double (the whole string).
absl::StatusOr<double> ParseDouble(absl::string_view text, absl::string_view what);
// `n` comma-separated finite doubles ("1,2,3"; spaces allowed).
absl::StatusOr<std::vector<double>> ParseDoubles(absl::string_view text, size_t n,
                                                 absl::string_view what);
absl::StatusOr<Vector3> ParseVector3(absl::string_view text, absl::string_view what);
// A time: "now", RFC 3339 ("2026-01-01T00:00:00.5Z") or seconds since the Unix epoch, read
// exactly as decimal digits ("1700000000.000000001"), never through a float.
absl::StatusOr<TimeNs> ParseTime(absl::string_view text, absl::string_view what);

// Rotation given in one of the CLI's forms (at most one set). Angles are radians unless
// `degrees`. quaternion: "w,x,y,z"; rpy: "roll,pitch,yaw" (R = Rz(yaw) Ry(pitch) Rx(roll));
// axis_angle: "ax,ay,az,angle" (the axis is normalised).
struct RotationArgs {
  std::string quaternion;
  std::string rpy;
  std::string axis_angle;
  bool degrees = false;
};
absl::StatusOr<Quaternion> ParseRotation(const RotationArgs& args);

// ---- text

// Fixed-point with `decimals` digits; values that round to zero print as 0 (never "-0").
std::string Num(double v, int decimals = 6);
std::string Vec(const Vector3& v, int decimals = 6);      // "[x, y, z]"
std::string Quat(const Quaternion& q, int decimals = 6);  // "[w, x, y, z]" (named w x y z)
std::string FormatTime(TimeNs t);  // RFC 3339, UTC, with as many fraction digits as needed
std::string FormatDurationNs(TimeNs d);

// The lines printed for a transform X_AB (translation, quaternion, roll-pitch-yaw, axis-angle,
// dual quaternion; the 4x4 matrix with `matrix`), each "label  value".
std::string TransformText(const RigidTransform& X, bool matrix);
// One line: "t=[x, y, z] rpy_deg=[r, p, y]" (3 decimals).
std::string PoseSummary(const RigidTransform& X);
std::string KindName(FrameKind kind);
std::string ChangeKindName(TreeChangeKind kind);

// ---- JSON

nlohmann::json TransformJson(const RigidTransform& X, bool matrix);
nlohmann::json FrameJson(const FrameInfo& frame);

}  // namespace frametree::cli

#endif  // FRAMETREE_CLIENT_CLI_FORMAT_H_
