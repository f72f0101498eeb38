// `frametree put NAME`: one frame, static or a dynamic frame's sample.
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "client/cli_commands.h"
#include "client/cli_common.h"
#include "client/cli_flags.h"
#include "client/cli_format.h"
#include "client/client.h"
#include "client/exit_codes.h"

namespace frametree::cli {

using nlohmann::json;

int Put(const std::vector<std::string>& args) {
  const char* synopsis =
      "put NAME [--parent=P] [--translation=X,Y,Z] [--quaternion=W,X,Y,Z | --rpy=R,P,Y | "
      "--axis_angle=AX,AY,AZ,ANGLE [--degrees]] [--static] [--stamp=TIME]";
  if (args.size() != 1) return Usage(synopsis);
  absl::StatusOr<Vector3> t = ParseVector3(absl::GetFlag(FLAGS_translation), "--translation");
  if (!t.ok()) return Fail(t.status());
  absl::StatusOr<Quaternion> r =
      ParseRotation({absl::GetFlag(FLAGS_quaternion), absl::GetFlag(FLAGS_rpy),
                     absl::GetFlag(FLAGS_axis_angle), absl::GetFlag(FLAGS_degrees)});
  if (!r.ok()) return Fail(r.status());
  PutFrame put;
  put.name = args[0];
  put.parent = absl::GetFlag(FLAGS_parent);
  // A root has no pose to sample: it is static.
  put.kind =
      absl::GetFlag(FLAGS_static) || put.parent.empty() ? FrameKind::kStatic : FrameKind::kDynamic;
  PoseInput pose{std::nullopt, RigidTransform::FromRotationTranslation(*r, *t)};
  if (!absl::GetFlag(FLAGS_stamp).empty()) {
    if (put.kind == FrameKind::kStatic) {
      return Fail(absl::InvalidArgumentError("--stamp applies to dynamic frames (no --static)"));
    }
    absl::StatusOr<TimeNs> stamp = ParseTime(absl::GetFlag(FLAGS_stamp), "--stamp");
    if (!stamp.ok()) return Fail(stamp.status());
    pose.stamp_ns = *stamp;
  }
  put.poses.push_back(pose);
  WriteBatch batch;
  batch.ops.push_back(put);
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<WriteResult> result = (*client)->PutFrames(batch);
  if (!result.ok()) return Fail(result.status());
  if (absl::GetFlag(FLAGS_json)) {
    PrintJson({{"frame", put.name},
               {"revision", result->revision},
               {"commit_time", FormatTime(result->commit_time_ns)}});
  } else {
    std::printf("put %s (%s, parent %s): revision %lld\n", put.name.c_str(),
                KindName(put.kind).c_str(), put.parent.empty() ? "none" : put.parent.c_str(),
                static_cast<long long>(result->revision));
  }
  return client::kExitOk;
}

}  // namespace frametree::cli
