add_executable(store_tests sqlite_store_test.cc)
# ZLIB: the tests re-seal edited log rows with their checksum.
find_package(ZLIB REQUIRED)
target_link_libraries(store_tests PRIVATE frametree::store ZLIB::ZLIB GTest::gtest_main)
frametree_target_options(store_tests)
gtest_discover_tests(store_tests TEST_PREFIX "store.")

# The etcd store against a real etcd member the test starts itself (Debian's etcd-server).
add_executable(etcd_store_tests etcd_store_test.cc)
target_link_libraries(etcd_store_tests PRIVATE frametree::store_etcd GTest::gtest_main)
frametree_target_options(etcd_store_tests)
add_test(NAME etcd.store COMMAND etcd_store_tests)
set_tests_properties(etcd.store PROPERTIES LABELS etcd RUN_SERIAL TRUE TIMEOUT 120)
