# Frame-tree tests: names, batches, history, lookups, snapshots, change feed (unit), and the
# reader/writer concurrency tests. All of them are in the ThreadSanitizer suite (scripts/test --tsan).
find_package(Threads REQUIRED)

add_executable(frametree_tree_test
  frame_name_test.cc
  frame_tree_test.cc
  lookup_test.cc
  snapshot_test.cc
  replay_gap_test.cc
  fast_append_test.cc
  commit_sample_test.cc
  recycle_test.cc
)
target_link_libraries(frametree_tree_test PRIVATE frametree::core GTest::gtest_main)
frametree_target_options(frametree_tree_test)
gtest_discover_tests(frametree_tree_test TEST_PREFIX "tree.")

add_executable(frametree_tree_concurrency_test concurrency_test.cc handoff_test.cc)
target_link_libraries(frametree_tree_concurrency_test PRIVATE
  frametree::core GTest::gtest_main Threads::Threads)
frametree_target_options(frametree_tree_concurrency_test)
gtest_discover_tests(frametree_tree_concurrency_test TEST_PREFIX "tree.")
