// The error vocabulary of the server's code: the ErrorDetail helpers and the grpc::Status
// encoding of the wire library (wire/error_detail.h, wire/grpc_status.h), named unqualified
// in namespace frametree::server, and the lookup run both a server and a mirror answer with
// (wire/run_lookup.h, wire/overflow.h).
#ifndef FRAMETREE_SERVER_ERRORS_H_
#define FRAMETREE_SERVER_ERRORS_H_

#include "wire/error_detail.h"
#include "wire/grpc_status.h"
#include "wire/overflow.h"
#include "wire/run_lookup.h"

namespace frametree::server {

using wire::CheckFrameName;
using wire::DetailOf;
using wire::FrameError;
using wire::InvalidField;
using wire::IsFinite;
using wire::kErrorDetailTypeUrl;
using wire::LookupOverflow;
using wire::LookupSpec;
using wire::ResultOverflow;
using wire::RunLookup;
using wire::ToGrpcStatus;
using wire::TooManyEntries;
using wire::ValidUtf8;
using wire::WithDetail;

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_ERRORS_H_
