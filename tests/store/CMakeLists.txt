add_executable(store_tests sqlite_store_test.cc sqlite_model_test.cc sqlite_log_test.cc
  sqlite_fold_test.cc sqlite_checkpointer_test.cc legacy_sqlite_test.cc frame_record_codec_test.cc
  write_queue_test.cc)
# ZLIB: the tests re-seal edited log rows with their checksum.
find_package(ZLIB REQUIRED)
target_link_libraries(store_tests PRIVATE frametree::store ZLIB::ZLIB GTest::gtest_main)
target_compile_definitions(store_tests PRIVATE
  FRAMETREE_STORE_TESTDATA="${CMAKE_CURRENT_SOURCE_DIR}/testdata")
frametree_target_options(store_tests)
gtest_discover_tests(store_tests TEST_PREFIX "store.")

# The etcd store's byte encodings, without an etcd member.
add_executable(etcd_values_tests legacy_etcd_values_test.cc)
target_link_libraries(etcd_values_tests PRIVATE frametree::store_etcd GTest::gtest_main)
target_compile_definitions(etcd_values_tests PRIVATE
  FRAMETREE_STORE_TESTDATA="${CMAKE_CURRENT_SOURCE_DIR}/testdata")
frametree_target_options(etcd_values_tests)
gtest_discover_tests(etcd_values_tests TEST_PREFIX "store.")

# The etcd store against a real etcd member the test starts itself (Debian's etcd-server).
add_executable(etcd_store_tests etcd_store_test.cc)
target_link_libraries(etcd_store_tests PRIVATE frametree::store_etcd GTest::gtest_main)
target_compile_definitions(etcd_store_tests PRIVATE
  FRAMETREE_STORE_TESTDATA="${CMAKE_CURRENT_SOURCE_DIR}/testdata")
frametree_target_options(etcd_store_tests)
add_test(NAME etcd.store COMMAND etcd_store_tests)
set_tests_properties(etcd.store PROPERTIES LABELS etcd RUN_SERIAL TRUE TIMEOUT 120)

# Batches beyond one etcd transaction, staged and folded (store/etcd_staging.h), and paged loads.
add_executable(etcd_staging_tests etcd_staging_test.cc)
target_link_libraries(etcd_staging_tests PRIVATE frametree::store_etcd GTest::gtest_main)
frametree_target_options(etcd_staging_tests)
add_test(NAME etcd.staging COMMAND etcd_staging_tests)
set_tests_properties(etcd.staging PROPERTIES LABELS etcd RUN_SERIAL TRUE TIMEOUT 240)
