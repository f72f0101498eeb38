# tf2's networked path (BufferServer / BufferClient over ROS 1), built only when Debian's
# libtf2-ros-dev and roscpp are found (scripts/install-deps.sh bench installs them).
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(FRAMETREE_TF2_ROS QUIET IMPORTED_TARGET tf2_ros roscpp)
endif()
if(FRAMETREE_TF2_ROS_FOUND)
  add_executable(tf2_ros_bench tf2_ros_bench.cc)
  # ROS 1 message headers do not compile as C++20.
  set_target_properties(tf2_ros_bench PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
  target_link_libraries(tf2_ros_bench PRIVATE PkgConfig::FRAMETREE_TF2_ROS)
  frametree_target_options(tf2_ros_bench)
else()
  message(STATUS "tf2_ros/roscpp (libtf2-ros-dev) not found: tf2_ros_bench is not built")
endif()
