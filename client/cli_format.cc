#include "client/cli_format.h"

#include <cmath>
#include <cstdint>
#include <numbers>

#include "absl/algorithm/container.h"
#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "absl/time/time.h"

namespace frametree::cli {
namespace {

constexpr double kDegPerRad = 180.0 / std::numbers::pi;

Vector3 Degrees(const Vector3& v) { return v * kDegPerRad; }

}  // namespace

// ---------------------------------------------------------------------------------- parsing

absl::StatusOr<double> ParseDouble(absl::string_view text, absl::string_view what) {
  double v = 0;
  const absl::string_view stripped = absl::StripAsciiWhitespace(text);
  if (!absl::SimpleAtod(stripped, &v) || !std::isfinite(v)) {
    return absl::InvalidArgumentError(absl::StrCat(what, ": '", text, "' is not a finite number"));
  }
  return v;
}

absl::StatusOr<std::vector<double>> ParseDoubles(absl::string_view text, size_t n,
                                                 absl::string_view what) {
  std::vector<absl::string_view> parts = absl::StrSplit(text, ',');
  if (parts.size() != n) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, ": expected ", n, " comma-separated numbers, got '", text, "'"));
  }
  std::vector<double> out;
  for (absl::string_view part : parts) {
    absl::StatusOr<double> v = ParseDouble(part, what);
    if (!v.ok()) return v.status();
    out.push_back(*v);
  }
  return out;
}

absl::StatusOr<Vector3> ParseVector3(absl::string_view text, absl::string_view what) {
  absl::StatusOr<std::vector<double>> v = ParseDoubles(text, 3, what);
  if (!v.ok()) return v.status();
  return Vector3((*v)[0], (*v)[1], (*v)[2]);
}

absl::StatusOr<TimeNs> ParseTime(absl::string_view text, absl::string_view what) {
  const std::string s(absl::StripAsciiWhitespace(text));
  if (s == "now") return absl::ToUnixNanos(absl::Now());
  if (s.find('T') != std::string::npos) {
    absl::Time t;
    std::string error;
    if (!absl::ParseTime(absl::RFC3339_full, s, &t, &error)) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, ": '", s, "' is not an RFC 3339 time: ", error));
    }
    return absl::ToUnixNanos(t);
  }
  // Decimal seconds, exactly: integer part and up to 9 fraction digits.
  absl::string_view rest = s;
  const bool negative = absl::ConsumePrefix(&rest, "-");
  std::vector<absl::string_view> parts = absl::StrSplit(rest, absl::MaxSplits('.', 1));
  int64_t seconds = 0;
  int64_t nanos = 0;
  const auto bad = [&] {
    return absl::InvalidArgumentError(absl::StrCat(
        what, ": '", s,
        "' is not a time (give 'now', RFC 3339 such as 2026-01-01T00:00:00Z, or seconds since "
        "the Unix epoch such as 1700000000.25)"));
  };
  if (parts[0].empty() || !absl::c_all_of(parts[0], absl::ascii_isdigit) ||
      !absl::SimpleAtoi(parts[0], &seconds)) {
    return bad();
  }
  if (parts.size() == 2) {
    absl::string_view frac = parts[1];
    if (frac.empty() || frac.size() > 9 || !absl::c_all_of(frac, absl::ascii_isdigit)) {
      return bad();
    }
    std::string padded(frac);
    padded.resize(9, '0');
    if (!absl::SimpleAtoi(padded, &nanos)) return bad();
  }
  int64_t ns = 0;
  if (__builtin_mul_overflow(seconds, int64_t{1'000'000'000}, &ns) ||
      __builtin_add_overflow(ns, nanos, &ns)) {
    return absl::InvalidArgumentError(absl::StrCat(what, ": '", s, "' is out of range"));
  }
  return negative ? -ns : ns;
}

absl::StatusOr<Quaternion> ParseRotation(const RotationArgs& args) {
  const int given =
      !args.quaternion.empty() + !args.rpy.empty() + !args.axis_angle.empty();  // NOLINT
  if (given > 1) {
    return absl::InvalidArgumentError("give at most one of --quaternion, --rpy and --axis_angle");
  }
  const double unit = args.degrees ? 1.0 / kDegPerRad : 1.0;
  if (!args.quaternion.empty()) {
    absl::StatusOr<std::vector<double>> q =
        ParseDoubles(args.quaternion, 4, "--quaternion w,x,y,z");
    if (!q.ok()) return q.status();
    const Quaternion r((*q)[0], (*q)[1], (*q)[2], (*q)[3]);
    if (std::abs(r.Norm() - 1.0) > RigidTransform::kUnitNormTolerance) {
      return absl::InvalidArgumentError(
          absl::StrCat("--quaternion: |q| = ", r.Norm(), " is not 1 (within ",
                       RigidTransform::kUnitNormTolerance, "); the order is w,x,y,z"));
    }
    return r.Normalized();
  }
  if (!args.rpy.empty()) {
    absl::StatusOr<Vector3> rpy = ParseVector3(args.rpy, "--rpy roll,pitch,yaw");
    if (!rpy.ok()) return rpy.status();
    return Quaternion::FromRollPitchYaw(rpy->x * unit, rpy->y * unit, rpy->z * unit);
  }
  if (!args.axis_angle.empty()) {
    absl::StatusOr<std::vector<double>> a =
        ParseDoubles(args.axis_angle, 4, "--axis_angle ax,ay,az,angle");
    if (!a.ok()) return a.status();
    const Vector3 axis((*a)[0], (*a)[1], (*a)[2]);
    if (axis.Norm() == 0) {
      return absl::InvalidArgumentError("--axis_angle: the axis must not be zero");
    }
    return Quaternion::FromAxisAngle(axis.Normalized(), (*a)[3] * unit);
  }
  return Quaternion::Identity();
}

// ---------------------------------------------------------------------------------- text

std::string Num(double v, int decimals) {
  std::string s = absl::StrFormat("%.*f", decimals, v);
  // "-0.000000" -> "0.000000": the sign of a value that rounds to zero means nothing.
  if (s[0] == '-' && s.find_first_not_of("-0.") == std::string::npos) s.erase(0, 1);
  return s;
}

std::string Vec(const Vector3& v, int decimals) {
  return absl::StrCat("[", Num(v.x, decimals), ", ", Num(v.y, decimals), ", ", Num(v.z, decimals),
                      "]");
}

std::string Quat(const Quaternion& q, int decimals) {
  return absl::StrCat("[", Num(q.w(), decimals), ", ", Num(q.x(), decimals), ", ",
                      Num(q.y(), decimals), ", ", Num(q.z(), decimals), "]");
}

std::string FormatTime(TimeNs t) {
  return absl::FormatTime("%Y-%m-%d%ET%H:%M:%E*SZ", absl::FromUnixNanos(t), absl::UTCTimeZone());
}

std::string FormatDurationNs(TimeNs d) { return absl::FormatDuration(absl::Nanoseconds(d)); }

std::string TransformText(const RigidTransform& X_in, bool matrix) {
  const RigidTransform X = X_in.Canonicalized();
  const Quaternion r = X.rotation();
  const RollPitchYaw rpy = r.ToRollPitchYaw();
  const Vector3 rpy_rad(rpy.roll, rpy.pitch, rpy.yaw);
  const AxisAngle aa = r.ToAxisAngle();
  const DualQuaternion& dq = X.dual_quaternion();
  std::string out;
  absl::StrAppend(&out, "translation      ", Vec(X.translation()), " m\n");
  absl::StrAppend(&out, "quaternion       ", Quat(r), " (w, x, y, z)\n");
  absl::StrAppend(&out, "roll-pitch-yaw   ", Vec(rpy_rad), " rad = ", Vec(Degrees(rpy_rad), 3),
                  " deg\n");
  absl::StrAppend(&out, "axis-angle       axis ", Vec(aa.axis), ", angle ", Num(aa.angle),
                  " rad = ", Num(aa.angle * kDegPerRad, 3), " deg\n");
  absl::StrAppend(&out, "dual quaternion  real ", Quat(dq.real()), " dual ", Quat(dq.dual()), "\n");
  if (matrix) {
    const Matrix4 m = X.ToMatrix4();
    for (int i = 0; i < 4; ++i) {
      absl::StrAppend(&out, i == 0 ? "matrix           [" : "                 [");
      for (int j = 0; j < 4; ++j) {
        absl::StrAppend(&out, j == 0 ? "" : " ", absl::StrFormat("%10s", Num(m[i][j])));
      }
      absl::StrAppend(&out, "]\n");
    }
  }
  return out;
}

std::string PoseSummary(const RigidTransform& X) {
  const RollPitchYaw rpy = X.rotation().ToRollPitchYaw();
  return absl::StrCat("t=", Vec(X.translation(), 3),
                      " rpy_deg=", Vec(Degrees(Vector3(rpy.roll, rpy.pitch, rpy.yaw)), 3));
}

std::string KindName(FrameKind kind) { return kind == FrameKind::kStatic ? "static" : "dynamic"; }

std::string ChangeKindName(TreeChangeKind kind) {
  switch (kind) {
    case TreeChangeKind::kCreated:
      return "created";
    case TreeChangeKind::kUpdated:
      return "updated";
    case TreeChangeKind::kReparented:
      return "reparented";
    case TreeChangeKind::kDeleted:
      return "deleted";
    case TreeChangeKind::kExpired:
      return "expired";
    case TreeChangeKind::kRetyped:
      return "retyped";
    case TreeChangeKind::kUnspecified:
      break;
  }
  return "changed";
}

// ---------------------------------------------------------------------------------- JSON

namespace {

// -0.0 prints as 0.0 (the sign of a zero means nothing here).
double Clean(double v) { return v == 0 ? 0.0 : v; }
nlohmann::json VecJson(const Vector3& v) {
  return nlohmann::json::array({Clean(v.x), Clean(v.y), Clean(v.z)});
}
nlohmann::json QuatJson(const Quaternion& q) {
  return {{"w", Clean(q.w())}, {"x", Clean(q.x())}, {"y", Clean(q.y())}, {"z", Clean(q.z())}};
}

}  // namespace

nlohmann::json TransformJson(const RigidTransform& X_in, bool matrix) {
  const RigidTransform X = X_in.Canonicalized();
  const Quaternion r = X.rotation();
  const RollPitchYaw rpy = r.ToRollPitchYaw();
  const AxisAngle aa = r.ToAxisAngle();
  nlohmann::json j;
  j["translation"] = VecJson(X.translation());
  j["quaternion"] = QuatJson(r);
  j["rpy"] = VecJson(Vector3(rpy.roll, rpy.pitch, rpy.yaw));
  j["axis_angle"] = {{"axis", VecJson(aa.axis)}, {"angle", Clean(aa.angle)}};
  j["dual_quaternion"] = {{"real", QuatJson(X.dual_quaternion().real())},
                          {"dual", QuatJson(X.dual_quaternion().dual())}};
  if (matrix) {
    const Matrix4 m = X.ToMatrix4();
    nlohmann::json rows = nlohmann::json::array();
    for (const auto& row : m) {
      rows.push_back(
          nlohmann::json::array({Clean(row[0]), Clean(row[1]), Clean(row[2]), Clean(row[3])}));
    }
    j["matrix"] = rows;
  }
  return j;
}

nlohmann::json FrameJson(const FrameInfo& f) {
  nlohmann::json j;
  j["name"] = f.name;
  j["parent"] = f.parent;
  j["kind"] = KindName(f.kind);
  const RigidTransform X = f.X_PC.Canonicalized();
  j["translation"] = VecJson(X.translation());
  j["quaternion"] = QuatJson(X.rotation());
  j["authority"] = f.authority;
  j["modified_revision"] = f.modified_revision;
  j["depth"] = f.depth;
  j["child_count"] = f.child_count;
  if (f.kind == FrameKind::kDynamic) {
    j["sample_count"] = f.sample_count;
    if (f.oldest_stamp_ns) j["oldest_stamp"] = FormatTime(*f.oldest_stamp_ns);
    if (f.newest_stamp_ns) j["newest_stamp"] = FormatTime(*f.newest_stamp_ns);
    if (f.history) {
      j["history_window_s"] = static_cast<double>(f.history->window_ns) * 1e-9;
      j["max_samples"] = f.history->max_samples;
    }
    if (f.ttl_ns) j["ttl_s"] = static_cast<double>(*f.ttl_ns) * 1e-9;
  }
  return j;
}

}  // namespace frametree::cli
