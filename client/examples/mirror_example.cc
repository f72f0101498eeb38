// A mirror (client/mirror.h): the server's tree copied into this process and kept current, so
// that lookups are answered here, without a round trip, exactly as the server answers them.
// The program puts world <- base, starts a mirror, writes a camera and reads that write back
// from the mirror (WaitForRevision), then looks the camera up in the mirror.
//
//   scripts/run &                               # a server on 127.0.0.1:50051
//   build/frametree-mirror-example [ADDRESS]    # default: $FRAMETREE_SERVER or 127.0.0.1:50051
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <numbers>
#include <string>
#include <tuple>

#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "client/client.h"
#include "client/mirror.h"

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
  for (auto [name, parent, X] :
       {std::tuple{"world", "", RigidTransform::Identity()},
        std::tuple{"base", "world",
                   RigidTransform::FromRotationTranslation(
                       Quaternion::FromAxisAngle(Vector3::UnitZ(), std::numbers::pi / 2),
                       Vector3(1, 0, 0))}}) {
    auto written = (*client)->PutStatic(name, parent, X);
    if (!written.ok()) return Fail("put", written.status());
  }

  // The whole tree ("" root); MirrorOptions also takes a subtree, how many revisions stay
  // readable, a staleness bound, the keepalive and the reconnection backoff.
  std::unique_ptr<frametree::Mirror> mirror = frametree::Mirror::Start(**client);
  if (absl::Status synced = mirror->WaitUntilSynced(absl::Now() + absl::Seconds(5)); !synced.ok()) {
    return Fail("mirror", synced);
  }
  std::printf("mirror synced at revision %lld\n", static_cast<long long>(mirror->revision()));

  // Read your write: a write goes to the server; the mirror has it once it has applied the
  // write's revision.
  auto written =
      (*client)->PutStatic("camera", "base", RigidTransform::FromTranslation(Vector3(0, 0, 0.5)));
  if (!written.ok()) return Fail("put", written.status());
  if (absl::Status s = mirror->WaitForRevision(written->revision, absl::Now() + absl::Seconds(5));
      !s.ok()) {
    return Fail("mirror", s);
  }

  // Answered in this process, at the revision the result names.
  auto X_world_camera = mirror->Lookup("world", "camera");
  if (!X_world_camera.ok()) return Fail("mirror lookup", X_world_camera.status());
  const Vector3 t = X_world_camera->X_TS.translation();
  std::printf("camera origin in world: [%.3f, %.3f, %.3f] (mirror, revision %lld)\n", t.x, t.y, t.z,
              static_cast<long long>(X_world_camera->revision));

  const frametree::MirrorStatus status = mirror->status();
  std::printf("mirror: %d frames, %s, %zu bytes\n", status.frames,
              frametree::MirrorStateName(status.state), status.approximate_bytes);
  return 0;
}
