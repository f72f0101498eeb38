add_executable(store_tests sqlite_store_test.cc)
target_link_libraries(store_tests PRIVATE frametree::store GTest::gtest_main)
frametree_target_options(store_tests)
gtest_discover_tests(store_tests TEST_PREFIX "store.")
