find_package(GTest REQUIRED)
include(GoogleTest)

# Each level of tests lives in its own folder: core (math), tree (frame tree), conformance
# (the test-vector runner), service (in-process server over a real channel), e2e (the real
# binaries), interop (a Python grpcio client), etcd (replicas on a real etcd cluster), lint
# (Dockerfile and formatting).
# Under ThreadSanitizer every test links the annotations of Abseil's (uninstrumented) locks.
if(FRAMETREE_TSAN)
  add_library(frametree_tsan_absl_sync OBJECT testing/tsan_absl_sync.cc)
  target_link_libraries(frametree_tsan_absl_sync PUBLIC absl::synchronization ${CMAKE_DL_LIBS})
  frametree_target_options(frametree_tsan_absl_sync)
  link_libraries(frametree_tsan_absl_sync)
endif()

foreach(dir core tree conformance store wire service client e2e interop etcd lint)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()

# What the ThreadSanitizer suite (scripts/test --tsan) runs.
add_custom_target(tsan_tests)
add_dependencies(tsan_tests frametree_tree_test frametree_tree_concurrency_test store_tests
  service_tests)

# Formatting is part of the test suite: clang-format --dry-run -Werror over our C++ sources.
find_program(FRAMETREE_CLANG_FORMAT NAMES clang-format clang-format-14)
if(FRAMETREE_CLANG_FORMAT)
  add_test(NAME format.clang_format
    COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-format ${FRAMETREE_CLANG_FORMAT}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
else()
  message(WARNING "clang-format not found: the format check is not registered")
endif()
