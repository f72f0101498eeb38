# Unit and property tests of the dual-quaternion core. Eigen is the independent reference
# (tests only: the library itself links Abseil alone).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)

add_executable(frametree_core_test
  dq_kernels_test.cc
  dual_number_test.cc
  dual_quaternion_test.cc
  quaternion_test.cc
  rigid_transform_test.cc
  property_test.cc
)
target_include_directories(frametree_core_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(frametree_core_test PRIVATE
  frametree::math
  Eigen3::Eigen
  absl::str_format
  GTest::gtest_main
)
frametree_target_options(frametree_core_test)
gtest_discover_tests(frametree_core_test TEST_PREFIX "core." DISCOVERY_TIMEOUT 60)
