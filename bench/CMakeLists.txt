# Benchmarks (Google Benchmark), each beside Eigen doing the same work.
find_package(benchmark REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/core_bench.cc)
  add_executable(core_bench core_bench.cc)
  target_link_libraries(core_bench PRIVATE frametree::math benchmark::benchmark Eigen3::Eigen)
  frametree_target_options(core_bench)
endif()

# ---- BEGIN tree_bench (owned by the frame-tree engineer) ----
# tf2 0.7 (Debian libtf2-dev) ships a catkin-style config; find the pieces directly and build
# tree_bench only when all of them are there.
find_path(FRAMETREE_TF2_INCLUDE_DIR tf2/buffer_core.h)
find_path(FRAMETREE_GEOMETRY_MSGS_INCLUDE_DIR geometry_msgs/TransformStamped.h)
find_library(FRAMETREE_TF2_LIBRARY tf2)
find_library(FRAMETREE_ROSTIME_LIBRARY rostime)
find_library(FRAMETREE_CONSOLE_BRIDGE_LIBRARY console_bridge)
if(FRAMETREE_TF2_INCLUDE_DIR AND FRAMETREE_GEOMETRY_MSGS_INCLUDE_DIR AND FRAMETREE_TF2_LIBRARY
   AND FRAMETREE_ROSTIME_LIBRARY AND FRAMETREE_CONSOLE_BRIDGE_LIBRARY)
  # ROS 1 message headers do not compile as C++20: the tf2 side is a C++17 library.
  add_library(tree_bench_tf2 STATIC tree_bench_tf2.cc)
  set_target_properties(tree_bench_tf2 PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
  # SYSTEM: tf2's headers are not -Wpedantic clean.
  target_include_directories(tree_bench_tf2 SYSTEM PRIVATE
    ${FRAMETREE_TF2_INCLUDE_DIR} ${FRAMETREE_GEOMETRY_MSGS_INCLUDE_DIR})
  target_link_libraries(tree_bench_tf2 PRIVATE
    ${FRAMETREE_TF2_LIBRARY} ${FRAMETREE_ROSTIME_LIBRARY} ${FRAMETREE_CONSOLE_BRIDGE_LIBRARY})
  frametree_target_options(tree_bench_tf2)
  add_executable(tree_bench tree_bench.cc tree_bench_mirror.cc)
  # tree_bench_mirror.cc: a Mirror of an in-process server beside the two.
  target_link_libraries(tree_bench PRIVATE
    frametree::tree frametree::client frametree::server benchmark::benchmark tree_bench_tf2)
  frametree_target_options(tree_bench)
  # The --memory mode and the fixtures it shares with the benchmarks.
  target_sources(tree_bench PRIVATE tree_bench_memory.cc)
else()
  message(STATUS "tf2 (libtf2-dev) not found: tree_bench is not built")
endif()
# ---- END tree_bench ----

# The SQLite store's Append alone, for callgrind instruction counts (store_append.cc).
add_executable(store_append store_append.cc)
target_link_libraries(store_append PRIVATE frametree::store absl::strings)
frametree_target_options(store_append)

# A restart's cost by tree size: Restore, and the SQLite store's Load then Restore.
add_executable(restore_bench restore_bench.cc)
target_link_libraries(restore_bench PRIVATE frametree::store benchmark::benchmark absl::strings)
frametree_target_options(restore_bench)

# The SQLite store's one-frame write latency after a bulk load (p50, p99, max).
add_executable(store_write_latency store_write_latency.cc)
target_link_libraries(store_write_latency PRIVATE frametree::store absl::strings)
frametree_target_options(store_write_latency)

# One small write on a big static tree, for callgrind instruction counts (write_scale.cc).
add_executable(write_scale write_scale.cc)
target_link_libraries(write_scale PRIVATE frametree::tree absl::strings)
frametree_target_options(write_scale)

# tf2's networked path, for the table beside frametree-load's unary Lookup.
add_subdirectory(tf2_ros)

# ---- BEGIN frametree-load (owned by the load-generator engineer) ----
add_subdirectory(load)
# ---- END frametree-load ----

# Mirror processes following one server, and a big tree's first sync (bench/mirror/).
add_subdirectory(mirror)
