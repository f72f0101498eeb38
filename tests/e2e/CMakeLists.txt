# End-to-end tests: Python (Debian's /usr/bin/python3) drives the real binaries.
find_program(FRAMETREE_SYSTEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH REQUIRED)

# A test that skips any of its cases exits 77 (tests/testing/unittest_main.py): ctest then
# reports it as skipped, with the reason in its output, never as passed.
function(frametree_e2e_test name script)
  add_test(NAME e2e.${name}
    COMMAND ${FRAMETREE_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/tests/testing/unittest_main.py ${script}
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(e2e.${name} PROPERTIES
    ENVIRONMENT "FRAMETREE_BUILD_DIR=${CMAKE_BINARY_DIR};PYTHONDONTWRITEBYTECODE=1"
    SKIP_RETURN_CODE 77 TIMEOUT 300)
endfunction()

frametree_e2e_test(server_lifecycle server_lifecycle_test)
frametree_e2e_test(shutdown shutdown_test)
frametree_e2e_test(store_crash store_crash_test)
frametree_e2e_test(store_faults store_faults_test)
frametree_e2e_test(cli cli_test)
frametree_e2e_test(security security_test)
frametree_e2e_test(hardening hardening_test)
frametree_e2e_test(flood flood_test)
frametree_e2e_test(paging paging_test)
frametree_e2e_test(mirror mirror_test)
