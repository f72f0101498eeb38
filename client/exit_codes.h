// The CLI's exit codes, one per class of error (documented in README.md).
#ifndef FRAMETREE_CLIENT_EXIT_CODES_H_
#define FRAMETREE_CLIENT_EXIT_CODES_H_

#include <grpcpp/grpcpp.h>

namespace frametree::client {

enum ExitCode : int {
  kExitOk = 0,
  kExitError = 1,        // any other failure (INTERNAL, UNKNOWN, DATA_LOSS, ...)
  kExitUsage = 2,        // bad command line
  kExitUnavailable = 3,  // server unreachable, not serving, or deadline exceeded
  kExitNotFound = 4,     // NOT_FOUND
  kExitInvalid = 5,      // INVALID_ARGUMENT
  kExitState = 6,        // FAILED_PRECONDITION, OUT_OF_RANGE, ABORTED, ALREADY_EXISTS
  kExitAuth = 7,         // UNAUTHENTICATED, PERMISSION_DENIED
  kExitLimit = 8,        // RESOURCE_EXHAUSTED
};

inline int ExitCodeFor(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return kExitOk;
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return kExitUnavailable;
    case grpc::StatusCode::NOT_FOUND:
      return kExitNotFound;
    case grpc::StatusCode::INVALID_ARGUMENT:
      return kExitInvalid;
    case grpc::StatusCode::FAILED_PRECONDITION:
    case grpc::StatusCode::OUT_OF_RANGE:
    case grpc::StatusCode::ABORTED:
    case grpc::StatusCode::ALREADY_EXISTS:
      return kExitState;
    case grpc::StatusCode::UNAUTHENTICATED:
    case grpc::StatusCode::PERMISSION_DENIED:
      return kExitAuth;
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return kExitLimit;
    default:
      return kExitError;
  }
}

}  // namespace frametree::client

#endif  // FRAMETREE_CLIENT_EXIT_CODES_H_
