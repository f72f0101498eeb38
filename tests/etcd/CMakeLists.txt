# The replicated store end to end: a 3-member etcd cluster (Debian's etcd-server, started by
# the test on free loopback ports) and two frametree-server replicas; one cluster at a time.
find_program(FRAMETREE_SYSTEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH REQUIRED)
add_test(NAME etcd.failover COMMAND ${FRAMETREE_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/tests/testing/unittest_main.py
  etcd_failover_test
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
set_tests_properties(etcd.failover PROPERTIES
  ENVIRONMENT "FRAMETREE_BUILD_DIR=${CMAKE_BINARY_DIR};PYTHONDONTWRITEBYTECODE=1"
  LABELS etcd RUN_SERIAL TRUE SKIP_RETURN_CODE 77 TIMEOUT 240)
add_test(NAME etcd.replica COMMAND ${FRAMETREE_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/tests/testing/unittest_main.py
  etcd_replica_test
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
set_tests_properties(etcd.replica PROPERTIES
  ENVIRONMENT "FRAMETREE_BUILD_DIR=${CMAKE_BINARY_DIR};PYTHONDONTWRITEBYTECODE=1"
  LABELS etcd RUN_SERIAL TRUE SKIP_RETURN_CODE 77 TIMEOUT 120)
# proto/etcd against etcd 3.4's own protos (fetched by scripts/fetch-etcd-protos, which
# scripts/install-deps.sh test runs); skipped, saying why, when they are not there.
add_test(NAME etcd.protos COMMAND ${FRAMETREE_SYSTEM_PYTHON} etcd_protos_test.py
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
set_tests_properties(etcd.protos PROPERTIES
  ENVIRONMENT "FRAMETREE_SOURCE_DIR=${PROJECT_SOURCE_DIR};PYTHONDONTWRITEBYTECODE=1"
  LABELS etcd SKIP_RETURN_CODE 77 TIMEOUT 60)
# Time-to-live expiry raced by three replicas on a 1-member etcd.
add_test(NAME etcd.ttl COMMAND ${FRAMETREE_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/tests/testing/unittest_main.py
  etcd_ttl_test
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
set_tests_properties(etcd.ttl PROPERTIES
  ENVIRONMENT "FRAMETREE_BUILD_DIR=${CMAKE_BINARY_DIR};PYTHONDONTWRITEBYTECODE=1"
  LABELS etcd RUN_SERIAL TRUE SKIP_RETURN_CODE 77 TIMEOUT 120)
# A 10,000-frame batch (staged, store/etcd_staging.h) with a replica or the etcd leader killed
# mid-commit, on a 3-member etcd with its default limits.
add_test(NAME etcd.big_batch COMMAND ${FRAMETREE_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/tests/testing/unittest_main.py
  etcd_big_batch_test
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
set_tests_properties(etcd.big_batch PROPERTIES
  ENVIRONMENT "FRAMETREE_BUILD_DIR=${CMAKE_BINARY_DIR};PYTHONDONTWRITEBYTECODE=1"
  LABELS etcd RUN_SERIAL TRUE SKIP_RETURN_CODE 77 TIMEOUT 240)
