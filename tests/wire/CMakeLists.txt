# The wire library on its own: every conversion round-trips, every check of what a client
# sends fails with the documented code, field and frame.
add_executable(wire_tests
  error_detail_test.cc
  frame_record_test.cc
  lookup_test.cc
  packed_test.cc
  time_test.cc
  transform_test.cc
  write_batch_test.cc)
target_link_libraries(wire_tests PRIVATE frametree::wire GTest::gtest_main)
frametree_target_options(wire_tests)
gtest_discover_tests(wire_tests TEST_PREFIX "wire." DISCOVERY_TIMEOUT 60)
