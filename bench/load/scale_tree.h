// The tree of the scale workload: N frames in all, a static root "world", N/100 static groups
// g<i> under it and the rest static leaves g<i>_l<j> (about 100 a group), plus one dynamic frame
// "probe" under world that the single-frame writes update. Frames are numbered in an order that
// puts parents first: world, probe, the groups, then each group's leaves together.
#ifndef FRAMETREE_BENCH_LOAD_SCALE_TREE_H_
#define FRAMETREE_BENCH_LOAD_SCALE_TREE_H_

#include <cstdint>
#include <string>

#include "frametree/v1/frametree.grpc.pb.h"

namespace frametree::load {

class ScaleTree {
 public:
  static constexpr int kMinFrames = 100;  // world, probe, one group and its leaves
  static constexpr const char* kProbe = "probe";

  explicit ScaleTree(int64_t frames);

  int64_t frames() const { return frames_; }
  int64_t groups() const { return groups_; }
  int64_t leaves() const { return leaves_; }
  // Upserts of frames [first, last) in `request`.
  void AddUpserts(int64_t first, int64_t last, frametree::v1::PutFramesRequest* request) const;
  // The name of the leaf the i-th lookup reads (spread over every group).
  std::string LeafName(int64_t i) const;

 private:
  // Leaf k's group and its index in the group.
  void LeafPlace(int64_t k, int64_t* group, int64_t* index) const;

  int64_t frames_, groups_, leaves_;
  int64_t per_group_, groups_with_one_more_;
};

}  // namespace frametree::load

#endif  // FRAMETREE_BENCH_LOAD_SCALE_TREE_H_
