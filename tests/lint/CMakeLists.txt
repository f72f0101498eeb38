# Lints the repository's Dockerfile with a real linter (npm's dockerfile-utils, installed by
# scripts/install-deps.sh test) and checks the project's own rules for it. The fixtures in
# testdata/ show that both checks fail when they should.

find_program(FRAMETREE_DOCKERFILE_UTILS dockerfile-utils)
if(NOT FRAMETREE_DOCKERFILE_UTILS)
  message(WARNING "dockerfile-utils not found: the Dockerfile lint tests will fail. "
                  "Install it with scripts/install-deps.sh test, then re-run cmake.")
endif()

set(_lint "${CMAKE_CURRENT_SOURCE_DIR}/lint-dockerfile.sh")
set(_policy "${CMAKE_CURRENT_SOURCE_DIR}/check-dockerfile-policy.sh")
set(_data "${CMAKE_CURRENT_SOURCE_DIR}/testdata")

add_test(NAME lint.dockerfile
         COMMAND bash "${_lint}" "${FRAMETREE_DOCKERFILE_UTILS}" "${PROJECT_SOURCE_DIR}/Dockerfile")
add_test(NAME lint.dockerfile_policy
         COMMAND bash "${_policy}" "${PROJECT_SOURCE_DIR}/Dockerfile")

# The checkers themselves: errors and warnings are reported, policy violations are caught.
add_test(NAME lint.linter_reports_errors
         COMMAND bash "${_lint}" "${FRAMETREE_DOCKERFILE_UTILS}" "${_data}/errors.Dockerfile"
                 --expect "Unknown instruction: RUNN" "Missing command after HEALTHCHECK CMD"
                          "Instruction has no arguments")
add_test(NAME lint.linter_reports_warnings
         COMMAND bash "${_lint}" "${FRAMETREE_DOCKERFILE_UTILS}" "${_data}/warnings.Dockerfile"
                 --expect "Instructions should be written in uppercase letters"
                          "MAINTAINER has been deprecated")
# These two must fail, and for the right reason: the pass regexes match only the failure reports
# (a crash or a missing linter does not print them).
add_test(NAME lint.warnings_fail_the_lint
         COMMAND bash "${_lint}" "${FRAMETREE_DOCKERFILE_UTILS}" "${_data}/warnings.Dockerfile")
set_tests_properties(lint.warnings_fail_the_lint PROPERTIES
  PASS_REGULAR_EXPRESSION "lint diagnostics \\(warnings count as failures\\)")
add_test(NAME lint.policy_catches_violations
         COMMAND bash "${_policy}" "${_data}/policy-violations.Dockerfile")
set_tests_properties(lint.policy_catches_violations PROPERTIES
  PASS_REGULAR_EXPRESSION "policy-violations.Dockerfile: 14 policy violation\\(s\\)")

set_tests_properties(
  lint.dockerfile lint.dockerfile_policy lint.linter_reports_errors lint.linter_reports_warnings
  lint.warnings_fail_the_lint lint.policy_catches_violations
  PROPERTIES LABELS lint)

# The layering check (cmake/FrametreeLayering.cmake) on a stand-in of the targets: it accepts the
# project's shape and refuses each forbidden link, naming it.
set(_layering "${CMAKE_CURRENT_SOURCE_DIR}/layering")
foreach(case none math_links_tree tree_links_protobuf math_links_grpc client_links_server)
  add_test(NAME lint.layering_${case}
           COMMAND ${CMAKE_COMMAND} -S "${_layering}" -B "${CMAKE_CURRENT_BINARY_DIR}/layering_${case}"
                   -DVIOLATION=${case})
  set_tests_properties(lint.layering_${case} PROPERTIES LABELS lint)
endforeach()
set_tests_properties(lint.layering_none PROPERTIES PASS_REGULAR_EXPRESSION "layering: accepted")
set_tests_properties(lint.layering_math_links_tree PROPERTIES
  PASS_REGULAR_EXPRESSION "layering: frametree_math links frametree_tree")
set_tests_properties(lint.layering_tree_links_protobuf PROPERTIES
  PASS_REGULAR_EXPRESSION "layering: frametree_tree links protobuf::libprotobuf")
set_tests_properties(lint.layering_math_links_grpc PROPERTIES
  PASS_REGULAR_EXPRESSION "layering: frametree_math links gRPC::grpc\\+\\+")
set_tests_properties(lint.layering_client_links_server PROPERTIES
  PASS_REGULAR_EXPRESSION "layering: frametree_client links frametree_server_lib")
