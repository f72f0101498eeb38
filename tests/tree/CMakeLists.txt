# Frame-tree tests: names, batches, history, lookups, snapshots, change feed (unit), and the
# reader/writer concurrency tests. All of them are in the ThreadSanitizer suite (scripts/test --tsan).
find_package(Threads REQUIRED)

add_executable(frametree_tree_test
  commit_sample_reuse_test.cc
  commit_sample_test.cc
  expiry_test.cc
  fast_append_test.cc
  frame_name_test.cc
  frame_tree_test.cc
  lookup_test.cc
  pair_watch_test.cc
  persistent_table_test.cc
  ttl_set_test.cc
  path_product_test.cc
  replay_sample_test.cc
  restore_replay_test.cc
  retained_bytes_test.cc
  retention_test.cc
  snapshot_reads_test.cc
  tree_writer_error_detail_test.cc
  tree_writer_test.cc
)
target_link_libraries(frametree_tree_test PRIVATE frametree::tree frametree_tree_internal
  GTest::gtest_main)
frametree_target_options(frametree_tree_test)
gtest_discover_tests(frametree_tree_test TEST_PREFIX "tree.")

add_executable(frametree_tree_concurrency_test concurrency_test.cc handoff_test.cc)
target_link_libraries(frametree_tree_concurrency_test PRIVATE
  frametree::tree GTest::gtest_main Threads::Threads)
frametree_target_options(frametree_tree_concurrency_test)
gtest_discover_tests(frametree_tree_concurrency_test TEST_PREFIX "tree.")
