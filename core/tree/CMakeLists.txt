# frametree_tree: the frame tree (snapshots, history, lookups, writers, the change feed) on
# frametree::math. src/internal/ holds the implementation headers: not on the public include
# path and not installed.
add_library(frametree_tree STATIC
  src/commit_sample.cc
  src/expiry.cc
  src/fast_append.cc
  src/frame_name.cc
  src/frame_tree.cc
  src/lookup.cc
  src/pair_watch.cc
  src/path_product.cc
  src/restore_replay.cc
  src/retention.cc
  src/snapshot_reads.cc
  src/staging.cc
  src/tree_writer.cc
)
add_library(frametree::tree ALIAS frametree_tree)
target_include_directories(frametree_tree
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(frametree_tree PUBLIC
  frametree::math
  absl::time absl::flat_hash_map absl::flat_hash_set absl::inlined_vector absl::cord
  absl::status absl::statusor absl::strings absl::span)
target_compile_features(frametree_tree PUBLIC cxx_std_20)
if(FRAMETREE_TSAN_PLANTED_RACE)
  target_compile_definitions(frametree_tree PRIVATE FRAMETREE_TREE_PLANTED_RACE)
endif()
frametree_target_options(frametree_tree)

# The implementation headers, for the tree's own white-box tests (tests/tree) only.
add_library(frametree_tree_internal INTERFACE)
target_include_directories(frametree_tree_internal INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(frametree_tree_internal INTERFACE frametree_tree)
