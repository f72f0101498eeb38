// tf2's own networked path, as ROS 1 users run it, for the benchmark table beside frametree's
// unary Lookup: a node holding a tf2_ros::Buffer fed by /tf (a TransformListener) and serving it
// through a tf2_ros::BufferServer, and clients that call tf2_ros::BufferClient::lookupTransform
// (an actionlib round trip per lookup) on the same chain frametree-load uses: world <- link_1
// <- ... <- link_8, latest (time 0).
//
//   tf2_ros_bench serve                       the node: publishes the chain on /tf at 20 Hz,
//                                             prints "ready" once it can transform, runs until
//                                             stdin closes or SIGTERM
//   tf2_ros_bench lookups SECONDS WARMUP_S    one client: prints a JSON line with its count,
//                                             elapsed time and latency percentiles
//
// ROS_MASTER_URI must name a running master (bench/tf2_ros/tf2_ros_bench.py starts one).
// Built only when Debian's libtf2-ros-dev and roscpp are found; C++17, as ROS 1 headers need.
#include <geometry_msgs/TransformStamped.h>
#include <ros/ros.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/buffer_client.h>
#include <tf2_ros/buffer_server.h>
#include <tf2_ros/transform_broadcaster.h>
#include <tf2_ros/transform_listener.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

namespace {

constexpr int kChainDepth = 8;  // as frametree-load's read tree

std::string Link(int i) { return i == 0 ? "world" : "link_" + std::to_string(i); }

std::vector<geometry_msgs::TransformStamped> Chain(const ros::Time& stamp) {
  std::vector<geometry_msgs::TransformStamped> chain;
  for (int i = 1; i <= kChainDepth; ++i) {
    geometry_msgs::TransformStamped t;
    t.header.stamp = stamp;
    t.header.frame_id = Link(i - 1);
    t.child_frame_id = Link(i);
    t.transform.translation.x = 0.5 * i;
    t.transform.rotation.w = 1.0;
    chain.push_back(t);
  }
  return chain;
}

int Serve() {
  ros::NodeHandle nh;
  tf2_ros::Buffer buffer;
  tf2_ros::TransformListener listener(buffer, nh, /*spin_thread=*/false);
  tf2_ros::BufferServer server(buffer, "tf2_buffer_server", /*auto_start=*/false);
  server.start();
  tf2_ros::TransformBroadcaster broadcaster;
  ros::AsyncSpinner spinner(2);
  spinner.start();
  std::atomic<bool> stdin_open{true};
  std::thread watch_stdin([&] {
    char c;
    while (read(0, &c, 1) > 0) {
    }
    stdin_open = false;
  });
  watch_stdin.detach();
  bool announced = false;
  ros::Rate rate(20);
  while (ros::ok() && stdin_open) {
    broadcaster.sendTransform(Chain(ros::Time::now()));
    if (!announced && buffer.canTransform("world", Link(kChainDepth), ros::Time(0))) {
      std::printf("ready\n");
      std::fflush(stdout);
      announced = true;
    }
    rate.sleep();
  }
  spinner.stop();
  return 0;
}

int Lookups(double seconds, double warmup) {
  tf2_ros::BufferClient client("tf2_buffer_server");
  ros::AsyncSpinner spinner(1);
  spinner.start();
  if (!client.waitForServer(ros::Duration(20))) {
    std::fprintf(stderr, "tf2_ros_bench: no BufferServer within 20 s\n");
    return 1;
  }
  using Clock = std::chrono::steady_clock;
  auto lookup = [&] {
    client.lookupTransform("world", Link(kChainDepth), ros::Time(0), ros::Duration(2));
  };
  try {
    for (const auto end = Clock::now() + std::chrono::duration<double>(warmup);
         Clock::now() < end;) {
      lookup();
    }
    std::vector<double> us;
    const auto start = Clock::now();
    const auto end = start + std::chrono::duration<double>(seconds);
    for (auto t = start; t < end;) {
      lookup();
      const auto done = Clock::now();
      us.push_back(std::chrono::duration<double, std::micro>(done - t).count());
      t = done;
    }
    const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
    std::sort(us.begin(), us.end());
    auto pct = [&](double p) { return us[static_cast<size_t>(p * (us.size() - 1))]; };
    std::printf("{\"lookups\": %zu, \"seconds\": %.4f, \"p50_us\": %.1f, \"p99_us\": %.1f}\n",
                us.size(), elapsed, pct(0.5), pct(0.99));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tf2_ros_bench: lookupTransform failed: %s\n", e.what());
    return 1;
  }
  spinner.stop();
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string role = argc > 1 ? argv[1] : "";
  if (role == "serve") {
    ros::init(argc, argv, "frametree_tf2_bench_server", ros::init_options::NoSigintHandler);
    return Serve();
  }
  if (role == "lookups" && argc > 3) {
    ros::init(argc, argv, "frametree_tf2_bench_client",
              ros::init_options::AnonymousName | ros::init_options::NoSigintHandler);
    return Lookups(std::atof(argv[2]), std::atof(argv[3]));
  }
  std::fprintf(stderr, "usage: tf2_ros_bench serve | lookups SECONDS WARMUP_SECONDS\n");
  return 2;
}
