// A request body that does not parse as the method's request message (a client built from
// another version of frametree.proto, a corrupt frame) reaches no handler: gRPC 1.51 answers it
// UNIMPLEMENTED with no message, as if the method were missing. This interceptor notices the
// missing request and rewrites that status to INVALID_ARGUMENT with an ErrorDetail naming the
// method and the message type expected.
#ifndef FRAMETREE_SERVER_REQUEST_PARSE_ERRORS_H_
#define FRAMETREE_SERVER_REQUEST_PARSE_ERRORS_H_

#include <grpcpp/support/server_interceptor.h>

namespace frametree::server {

class RequestParseErrors final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  // Intercepts the typed methods of frametree.v1.FrameTree only.
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override;
};

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_REQUEST_PARSE_ERRORS_H_
