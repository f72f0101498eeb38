add_executable(service_tests
  auth_test.cc
  auth_service_test.cc
  error_detail_test.cc
  revision_waiters_test.cc
  health_service_test.cc
  list_frames_paging_test.cc
  mirror_feed_test.cc
  frametree_service_test.cc frametree_service_watch_test.cc
  prefix_access_test.cc
  presence_test.cc
  watch_hub_test.cc
  write_path_error_detail_test.cc
  write_path_test.cc
  time_travel_test.cc
  watch_snapshot_test.cc
  watch_transform_test.cc
  watch_tree_events_test.cc
  wire_transform_test.cc)
target_link_libraries(service_tests PRIVATE frametree::server frametree::client GTest::gtest_main)
frametree_target_options(service_tests)
gtest_discover_tests(service_tests TEST_PREFIX "service." DISCOVERY_TIMEOUT 60)
