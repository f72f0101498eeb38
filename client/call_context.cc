#include "client/call_context.h"

#include <random>

#include "absl/strings/str_cat.h"

namespace frametree::client {

absl::Duration Jittered(absl::Duration base, double jitter) {
  thread_local std::minstd_rand rng{std::random_device{}()};
  if (jitter <= 0) return base;
  std::uniform_real_distribution<double> spread(1.0 - jitter, 1.0 + jitter);
  return base * spread(rng);
}

void Prepare(grpc::ClientContext& context, absl::Time deadline, const std::string& token) {
  if (deadline != absl::InfiniteFuture()) context.set_deadline(absl::ToChronoTime(deadline));
  if (!token.empty()) context.AddMetadata("authorization", absl::StrCat("Bearer ", token));
}

}  // namespace frametree::client
