#include "bench/load/calls.h"

#include <chrono>
#include <cstdio>
#include <cstdlib>

namespace frametree::load {

std::shared_ptr<grpc::Channel> Connect(const std::string& address, int id,
                                       std::shared_ptr<grpc::ChannelCredentials> credentials,
                                       const std::string& server_name) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(-1);
  args.SetMaxSendMessageSize(-1);
  // A distinct argument makes a distinct connection (gRPC shares subchannels otherwise).
  args.SetInt("frametree.bench.connection", id);
  if (!server_name.empty()) args.SetSslTargetNameOverride(server_name);
  auto channel = grpc::CreateCustomChannel(address, credentials, args);
  if (!channel->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(10))) {
    std::fprintf(stderr, "frametree-load: cannot connect to %s\n", address.c_str());
    std::exit(1);
  }
  return channel;
}

void PutOrDie(ft::FrameTree::Stub* stub, const ft::PutFramesRequest& request) {
  grpc::ClientContext context;
  ft::PutFramesResponse response;
  grpc::Status s = stub->PutFrames(&context, request, &response);
  if (!s.ok()) {
    std::fprintf(stderr, "frametree-load: setup PutFrames failed: %d %s\n", s.error_code(),
                 s.error_message().c_str());
    std::exit(1);
  }
}

}  // namespace frametree::load
