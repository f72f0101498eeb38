# frametree_math: dual numbers, quaternions, dual quaternions, rigid transforms and their
# kernels (dq_kernels.h). Depends on Abseil alone.
add_library(frametree_math STATIC
  src/dual_number.cc
  src/dual_quaternion.cc
  src/quaternion.cc
  src/rigid_transform.cc
)
add_library(frametree::math ALIAS frametree_math)
target_include_directories(frametree_math PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(frametree_math PUBLIC
  absl::status
  absl::statusor
  absl::strings
  absl::span
)
target_compile_features(frametree_math PUBLIC cxx_std_20)
frametree_target_options(frametree_math)
