// The README's example: a robot with a camera, put into a frametree server, then the camera's
// pose in the world looked up and a point seen by the camera expressed in the world.
//
//   scripts/run &                           # a server on 127.0.0.1:50051
//   build/frametree-example [ADDRESS]       # default: $FRAMETREE_SERVER or 127.0.0.1:50051
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <string>
#include <tuple>

#include "client/client.h"

namespace {

int Fail(const char* what, const absl::Status& status) {
  std::fprintf(stderr, "%s: %s: %s\n", what, frametree::StatusCodeName(status.code()),
               std::string(status.message()).c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  using frametree::Quaternion;
  using frametree::RigidTransform;
  using frametree::Vector3;
  const char* env = std::getenv("FRAMETREE_SERVER");
  const std::string address = argc > 1 ? argv[1] : (env != nullptr ? env : "127.0.0.1:50051");

  auto client = frametree::Client::Connect(address);
  if (!client.ok()) return Fail("connect", client.status());

  // world <- base (1 m along x, turned 90° about z) <- camera (0.5 m up): static frames, each
  // given by its pose in its parent, X_parent_child.
  const RigidTransform X_world_base = RigidTransform::FromRotationTranslation(
      Quaternion::FromAxisAngle(Vector3::UnitZ(), std::numbers::pi / 2), Vector3(1, 0, 0));
  const RigidTransform X_base_camera = RigidTransform::FromTranslation(Vector3(0, 0, 0.5));
  for (auto [name, parent, X] :
       {std::tuple{"world", "", RigidTransform::Identity()},
        std::tuple{"base", "world", X_world_base}, std::tuple{"camera", "base", X_base_camera}}) {
    auto written = (*client)->PutStatic(name, parent, X);
    if (!written.ok()) return Fail("put", written.status());
    std::printf("put %s: revision %lld\n", name, static_cast<long long>(written->revision));
  }

  // X_world_camera: p_world = X_world_camera * p_camera (as tf2's lookupTransform).
  auto X_world_camera = (*client)->Lookup("world", "camera");
  if (!X_world_camera.ok()) return Fail("lookup", X_world_camera.status());
  const Vector3 t = X_world_camera->X_TS.translation();
  std::printf("camera origin in world: [%.3f, %.3f, %.3f]\n", t.x, t.y, t.z);

  // A point 2 m in front of the camera (its x axis), in world coordinates.
  const Vector3 p_world = X_world_camera->X_TS * Vector3(2, 0, 0);
  std::printf("p_world = [%.3f, %.3f, %.3f]\n", p_world.x, p_world.y, p_world.z);

  // Errors carry the server's detail: here the frame that does not exist.
  auto missing = (*client)->Lookup("world", "no_such_frame");
  if (auto detail = frametree::GetErrorDetail(missing.status())) {
    std::printf("lookup of a missing frame: %s (frame '%s')\n",
                frametree::StatusCodeName(missing.status().code()), detail->frame().c_str());
  }
  return 0;
}
