// The tree every workload reads: a static root "world" and a chain of dynamic frames
// link_1..link_8, and the requests made of it.
#ifndef FRAMETREE_BENCH_LOAD_CHAIN_H_
#define FRAMETREE_BENCH_LOAD_CHAIN_H_

#include <string>

#include "frametree/v1/frametree.grpc.pb.h"

namespace frametree::load {

namespace ft = frametree::v1;

constexpr int kChainDepth = 8;  // world <- link_1 <- ... <- link_8

// "link_<i>".
std::string Link(int i);
// Upsert of a dynamic frame with one sample at the commit time.
void AddSampleUpsert(ft::PutFramesRequest* request, const std::string& name,
                     const std::string& parent, double x);
// Creates (or updates) the chain on the server; exits on failure.
void SetUpTree(ft::FrameTree::Stub* stub);
// The latest pose of link_<source> in link_<target> (target 0: "world").
ft::LookupRequest ChainLookup(int source, int target);

}  // namespace frametree::load

#endif  // FRAMETREE_BENCH_LOAD_CHAIN_H_
