// Channels to the servers under load and the unary callback calls the loops issue on them.
#ifndef FRAMETREE_BENCH_LOAD_CALLS_H_
#define FRAMETREE_BENCH_LOAD_CALLS_H_

#include <grpcpp/grpcpp.h>

#include <functional>
#include <memory>
#include <string>

#include "bench/load/loops.h"
#include "frametree/v1/frametree.grpc.pb.h"

namespace frametree::load {

namespace ft = frametree::v1;

// A channel to `address` with its own connection `id` (gRPC shares subchannels otherwise);
// exits if it does not connect within 10 s.
std::shared_ptr<grpc::Channel> Connect(
    const std::string& address, int id,
    std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials(),
    const std::string& server_name = "");

template <class Response>
struct CallState {
  grpc::ClientContext context;
  Response response;
};

// A unary callback call of `method` with a shared request (alive for the whole run).
template <class Stub, class Request, class Response>
Issue UnaryIssue(Stub* stub,
                 void (Stub::async_interface::*method)(grpc::ClientContext*, const Request*,
                                                       Response*,
                                                       std::function<void(grpc::Status)>),
                 const Request* request) {
  return [stub, method, request](std::function<void(const grpc::Status&)> done) {
    auto* call = new CallState<Response>();
    (stub->async()->*method)(&call->context, request, &call->response,
                             [call, done = std::move(done)](grpc::Status status) {
                               done(status);
                               delete call;
                             });
  };
}

// A setup PutFrames; exits on failure.
void PutOrDie(ft::FrameTree::Stub* stub, const ft::PutFramesRequest& request);

}  // namespace frametree::load

#endif  // FRAMETREE_BENCH_LOAD_CALLS_H_
