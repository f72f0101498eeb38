# Interop: Debian's Python grpcio client, stubs generated at test time from proto/.
find_program(FRAMETREE_SYSTEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH REQUIRED)

add_test(NAME interop.python_client
  COMMAND ${FRAMETREE_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/tests/testing/unittest_main.py interop_test
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})

# Every tree and timed_tree vector case through the API of the real server binary.
add_test(NAME interop.vectors_via_api
  COMMAND ${FRAMETREE_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/vectors_via_api.py
    --server-binary=$<TARGET_FILE:frametree-server>
    ${PROJECT_SOURCE_DIR}/tests/data/vectors_public.json
    ${PROJECT_SOURCE_DIR}/tests/data/timed_public.json)

set_tests_properties(interop.python_client interop.vectors_via_api PROPERTIES
  ENVIRONMENT "FRAMETREE_BUILD_DIR=${CMAKE_BINARY_DIR};PYTHONDONTWRITEBYTECODE=1"
  SKIP_RETURN_CODE 77 TIMEOUT 300)

# Negative tests of vectors_via_api.py: corrupted timed vectors and a server answering nothing.
add_test(NAME interop.vectors_via_api_rejects_corrupt
  COMMAND ${FRAMETREE_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/corrupt_vectors_via_api.py
    $<TARGET_FILE:frametree-server>
    ${PROJECT_SOURCE_DIR}/tests/data/timed_public.json
    ${PROJECT_SOURCE_DIR}/tests/data/vectors_public.json)
set_tests_properties(interop.vectors_via_api_rejects_corrupt PROPERTIES
  ENVIRONMENT "PYTHONDONTWRITEBYTECODE=1" TIMEOUT 300)
