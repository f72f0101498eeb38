# The replicated store end to end: a 3-member etcd cluster (Debian's etcd-server, started by
# the test on free loopback ports) and two frametree-server replicas; one cluster at a time.
find_program(FRAMETREE_SYSTEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH REQUIRED)
add_test(NAME etcd.failover COMMAND ${FRAMETREE_SYSTEM_PYTHON} -m unittest -v etcd_failover_test
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
set_tests_properties(etcd.failover PROPERTIES
  ENVIRONMENT "FRAMETREE_BUILD_DIR=${CMAKE_BINARY_DIR};PYTHONDONTWRITEBYTECODE=1"
  LABELS etcd RUN_SERIAL TRUE TIMEOUT 240)
add_test(NAME etcd.replica COMMAND ${FRAMETREE_SYSTEM_PYTHON} -m unittest -v etcd_replica_test
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
set_tests_properties(etcd.replica PROPERTIES
  ENVIRONMENT "FRAMETREE_BUILD_DIR=${CMAKE_BINARY_DIR};PYTHONDONTWRITEBYTECODE=1"
  LABELS etcd RUN_SERIAL TRUE TIMEOUT 120)
