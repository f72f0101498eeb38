// A thin wrapper over tf2::BufferCore for tree_bench. ROS 1 message headers do not compile as
// C++20 (they use std::allocator<void>::rebind), so tf2 lives in its own C++17 file and
// tree_bench sees only this interface. Exceptions from tf2 stay inside the wrapper.
#ifndef FRAMETREE_BENCH_TREE_BENCH_TF2_H_
#define FRAMETREE_BENCH_TREE_BENCH_TF2_H_

#include <cstdint>
#include <memory>
#include <string>

namespace tf2_baseline {

struct Pose {
  double qw = 1, qx = 0, qy = 0, qz = 0;
  double tx = 0, ty = 0, tz = 0;
};

class Buffer {
 public:
  explicit Buffer(double cache_seconds);
  ~Buffer();
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;

  // setTransform of one geometry_msgs::TransformStamped built here.
  bool Set(const std::string& parent, const std::string& child, int64_t stamp_ns, const Pose& p);
  // A prepared message (built once), re-sent with a new stamp: the cost of setTransform alone.
  int Prepare(const std::string& parent, const std::string& child, const Pose& p);
  bool SetPrepared(int handle, int64_t stamp_ns);
  // lookupTransform(target, source, time); time_ns = 0 is tf2's "latest" (ros::Time(0)).
  bool Lookup(const std::string& target, const std::string& source, int64_t time_ns, Pose* out);
  // lookupTransform(target, t1, source, t2, fixed).
  bool LookupTimeTravel(const std::string& target, int64_t t1_ns, const std::string& source,
                        int64_t t2_ns, const std::string& fixed, Pose* out);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tf2_baseline

#endif  // FRAMETREE_BENCH_TREE_BENCH_TF2_H_
