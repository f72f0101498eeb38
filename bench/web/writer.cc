// frametree-web-bench-writer: the load of bench/web/web_bench.js. It creates --frames dynamic
// frames under a root and then writes, --rate times a second for --duration, one batch with a
// new sample of every frame (stamped now): each batch is one revision that changes every frame.
// Prints the batches written and the rate reached (also when stopped early by SIGTERM/SIGINT).
#include <cmath>
#include <csignal>
#include <cstdio>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "client/client.h"

ABSL_FLAG(std::string, server, "127.0.0.1:50051", "The frametree server.");
ABSL_FLAG(int, frames, 100, "Dynamic frames, all changing in every batch.");
ABSL_FLAG(double, rate, 100, "Batches per second.");
ABSL_FLAG(absl::Duration, duration, absl::Seconds(10), "How long to write.");

namespace {
volatile std::sig_atomic_t g_stop = 0;
void OnSignal(int) { g_stop = 1; }
}  // namespace

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  std::signal(SIGTERM, OnSignal);
  std::signal(SIGINT, OnSignal);
  using namespace frametree;
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(absl::GetFlag(FLAGS_server));
  if (!client.ok()) return 1;
  const int n = absl::GetFlag(FLAGS_frames);
  if (!(*client)->PutStatic("bench_world", "", RigidTransform::Identity()).ok()) return 1;
  const absl::Duration period = absl::Seconds(1) / absl::GetFlag(FLAGS_rate);
  const absl::Time start = absl::Now(), end = start + absl::GetFlag(FLAGS_duration);
  int64_t batches = 0, errors = 0;
  for (absl::Time next = start; next < end && !g_stop; next += period) {
    absl::SleepFor(next - absl::Now());
    const double t = absl::ToDoubleSeconds(absl::Now() - start);
    WriteBatch batch;
    for (int i = 0; i < n; ++i) {
      PutFrame put;
      put.name = absl::StrFormat("bench/f%03d", i);
      put.parent = "bench_world";
      put.kind = FrameKind::kDynamic;
      const double a = t + 0.1 * i;
      put.poses.push_back(
          PoseInput{absl::ToUnixNanos(absl::Now()),
                    RigidTransform::FromRotationTranslation(
                        Quaternion::FromRollPitchYaw(0, 0, a),
                        Vector3((i % 10) + std::cos(a) * 0.3, (i / 10) + std::sin(a) * 0.3, 0))});
      batch.ops.push_back(std::move(put));
    }
    if ((*client)->PutFrames(batch).ok())
      ++batches;
    else
      ++errors;
  }
  const double secs = absl::ToDoubleSeconds(absl::Now() - start);
  std::printf("{\"batches\": %lld, \"errors\": %lld, \"rate\": %.1f}\n",
              static_cast<long long>(batches), static_cast<long long>(errors), batches / secs);
  return errors == 0 ? 0 : 1;
}
