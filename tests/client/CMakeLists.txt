# The client library against a real in-process server over TCP (and a TCP proxy that cuts
# connections or switches servers): typed calls, errors, retries, deadlines, watch resumption.
add_executable(client_tests client_test.cc client_paging_test.cc)
target_link_libraries(client_tests PRIVATE frametree::client frametree::server GTest::gtest_main)
frametree_target_options(client_tests)
gtest_discover_tests(client_tests TEST_PREFIX "client." DISCOVERY_TIMEOUT 60
  PROPERTIES TIMEOUT 120)

# frametree::Mirror against a real in-process server: equal answers at every revision, resume,
# resync, subtrees, prefixes, staleness, concurrent readers.
add_executable(mirror_reader mirror_reader_main.cc)
target_link_libraries(mirror_reader PRIVATE frametree::client)
frametree_target_options(mirror_reader)
find_package(nlohmann_json 3 REQUIRED)
add_executable(mirror_tests mirror_test.cc mirror_apply_test.cc mirror_follow_test.cc
  mirror_concurrency_test.cc
  mirror_vectors_test.cc ${PROJECT_SOURCE_DIR}/tests/conformance/case_common.cc)
target_include_directories(mirror_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/conformance)
target_link_libraries(mirror_tests PRIVATE
  frametree::client frametree::server nlohmann_json::nlohmann_json absl::str_format
  GTest::gtest_main)
target_compile_definitions(mirror_tests PRIVATE FRAMETREE_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
target_compile_definitions(mirror_tests PRIVATE MIRROR_READER_PATH="$<TARGET_FILE:mirror_reader>")
add_dependencies(mirror_tests mirror_reader)
frametree_target_options(mirror_tests)
gtest_discover_tests(mirror_tests TEST_PREFIX "mirror." DISCOVERY_TIMEOUT 60
  PROPERTIES TIMEOUT 180)
