# frametree_core: the dual-quaternion mathematics and the frame tree. C++20 + Abseil only
# (no gRPC, no Protobuf: the layering is enforced by this link line).

add_library(frametree_core STATIC
  src/dual_number.cc
  src/dual_quaternion.cc
  src/quaternion.cc
  src/rigid_transform.cc
)

# ---- BEGIN frame-tree sources (owned by the frame-tree engineer) ----
target_sources(frametree_core PRIVATE src/frame_name.cc src/frame_tree.cc)
target_link_libraries(frametree_core PUBLIC
  absl::time absl::flat_hash_map absl::flat_hash_set absl::inlined_vector
  absl::cord)
# ---- END frame-tree sources ----

add_library(frametree::core ALIAS frametree_core)
target_include_directories(frametree_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(frametree_core PUBLIC
  absl::status
  absl::statusor
  absl::strings
  absl::span
)
target_compile_features(frametree_core PUBLIC cxx_std_20)
if(FRAMETREE_TSAN_PLANTED_RACE)
  target_compile_definitions(frametree_core PRIVATE FRAMETREE_TREE_PLANTED_RACE)
endif()
frametree_target_options(frametree_core)
