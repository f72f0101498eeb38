// What every call and watch stream of the client sets up: its context (deadline, bearer token)
// and the spread of its retry backoff.
#ifndef FRAMETREE_CLIENT_CALL_CONTEXT_H_
#define FRAMETREE_CLIENT_CALL_CONTEXT_H_

#include <grpcpp/grpcpp.h>

#include <string>

#include "absl/time/time.h"

namespace frametree::client {

// A wait of `base` spread by ±jitter (a fraction).
absl::Duration Jittered(absl::Duration base, double jitter);
// The call's deadline (none for absl::InfiniteFuture()) and its bearer token, if any.
void Prepare(grpc::ClientContext& context, absl::Time deadline, const std::string& token);

}  // namespace frametree::client

#endif  // FRAMETREE_CLIENT_CALL_CONTEXT_H_
