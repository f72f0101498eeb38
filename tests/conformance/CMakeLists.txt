# frametree-vectors: the conformance runner over the test-vector files (tests/data/*.json).
find_package(nlohmann_json 3 REQUIRED)

add_executable(frametree_vectors
  vectors_main.cc
  case_common.cc
  tree_cases.cc
)
set_target_properties(frametree_vectors PROPERTIES OUTPUT_NAME frametree-vectors)
target_include_directories(frametree_vectors PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(frametree_vectors PRIVATE
  frametree::tree
  nlohmann_json::nlohmann_json
  absl::strings
  absl::str_format
  absl::status
  absl::statusor
)
frametree_target_options(frametree_vectors)
frametree_binary(frametree_vectors)

set(FRAMETREE_VECTORS_PUBLIC ${PROJECT_SOURCE_DIR}/tests/data/vectors_public.json)
add_test(NAME conformance.vectors_public
  COMMAND frametree_vectors ${FRAMETREE_VECTORS_PUBLIC})

# Negative tests: the runner must fail on a copy with one perturbed expected value, and on
# a case kind it does not know. The script builds the copies at test time.
find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND)
  add_test(NAME conformance.rejects_perturbed_expected
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/corrupt_vectors.py
            $<TARGET_FILE:frametree_vectors> ${FRAMETREE_VECTORS_PUBLIC}
            ${CMAKE_CURRENT_BINARY_DIR})
endif()

# timed_tree cases (int64-ns stamps), evaluated through the FrameTree (frame-tree engineer).
add_test(NAME conformance.timed_public
  COMMAND frametree_vectors ${PROJECT_SOURCE_DIR}/tests/data/timed_public.json)
