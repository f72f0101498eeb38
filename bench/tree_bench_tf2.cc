// Compiled as C++17: see tree_bench_tf2.h.
#include "tree_bench_tf2.h"

#include <exception>
#include <vector>

#include "geometry_msgs/TransformStamped.h"
#include "tf2/buffer_core.h"

namespace tf2_baseline {
namespace {

ros::Time ToRos(int64_t t) {
  return ros::Time(static_cast<uint32_t>(t / 1'000'000'000),
                   static_cast<uint32_t>(t % 1'000'000'000));
}

geometry_msgs::TransformStamped ToMsg(const std::string& parent, const std::string& child,
                                      int64_t stamp, const Pose& p) {
  geometry_msgs::TransformStamped m;
  m.header.stamp = ToRos(stamp);
  m.header.frame_id = parent;
  m.child_frame_id = child;
  m.transform.translation.x = p.tx;
  m.transform.translation.y = p.ty;
  m.transform.translation.z = p.tz;
  m.transform.rotation.x = p.qx;
  m.transform.rotation.y = p.qy;
  m.transform.rotation.z = p.qz;
  m.transform.rotation.w = p.qw;
  return m;
}

void FromMsg(const geometry_msgs::TransformStamped& m, Pose* out) {
  out->tx = m.transform.translation.x;
  out->ty = m.transform.translation.y;
  out->tz = m.transform.translation.z;
  out->qx = m.transform.rotation.x;
  out->qy = m.transform.rotation.y;
  out->qz = m.transform.rotation.z;
  out->qw = m.transform.rotation.w;
}

}  // namespace

struct Buffer::Impl {
  explicit Impl(double cache_seconds) : core(ros::Duration(cache_seconds)) {}
  tf2::BufferCore core;
  std::vector<geometry_msgs::TransformStamped> prepared;
};

Buffer::Buffer(double cache_seconds) : impl_(std::make_unique<Impl>(cache_seconds)) {}
Buffer::~Buffer() = default;

bool Buffer::Set(const std::string& parent, const std::string& child, int64_t stamp_ns,
                 const Pose& p) {
  return impl_->core.setTransform(ToMsg(parent, child, stamp_ns, p), "bench");
}

int Buffer::Prepare(const std::string& parent, const std::string& child, const Pose& p) {
  impl_->prepared.push_back(ToMsg(parent, child, 0, p));
  return static_cast<int>(impl_->prepared.size()) - 1;
}

bool Buffer::SetPrepared(int handle, int64_t stamp_ns) {
  geometry_msgs::TransformStamped& m = impl_->prepared[static_cast<size_t>(handle)];
  m.header.stamp = ToRos(stamp_ns);
  return impl_->core.setTransform(m, "bench");
}

bool Buffer::Lookup(const std::string& target, const std::string& source, int64_t time_ns,
                    Pose* out) {
  try {
    FromMsg(
        impl_->core.lookupTransform(target, source, time_ns == 0 ? ros::Time(0) : ToRos(time_ns)),
        out);
    return true;
  } catch (const std::exception&) {
    return false;
  }
}

bool Buffer::LookupTimeTravel(const std::string& target, int64_t t1_ns, const std::string& source,
                              int64_t t2_ns, const std::string& fixed, Pose* out) {
  try {
    FromMsg(impl_->core.lookupTransform(target, ToRos(t1_ns), source, ToRos(t2_ns), fixed), out);
    return true;
  } catch (const std::exception&) {
    return false;
  }
}

}  // namespace tf2_baseline
