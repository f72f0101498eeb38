# frametree-load: the load generator and its echo baseline (bench/load/echo.proto).
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_program(FRAMETREE_GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)

# Generated under gen/ at the proto's path from the source root: #include "bench/load/echo.pb.h".
set(_gen ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(_stem ${_gen}/bench/load/echo)
add_custom_command(
  OUTPUT ${_stem}.pb.h ${_stem}.pb.cc ${_stem}.grpc.pb.h ${_stem}.grpc.pb.cc
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_gen}
  COMMAND protobuf::protoc
    --cpp_out=${_gen} --grpc_out=${_gen}
    --plugin=protoc-gen-grpc=${FRAMETREE_GRPC_CPP_PLUGIN}
    -I ${PROJECT_SOURCE_DIR}
    ${PROJECT_SOURCE_DIR}/bench/load/echo.proto
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/echo.proto protobuf::protoc
  COMMENT "protoc bench/load/echo.proto"
  VERBATIM)
add_library(frametree_bench_echo_proto STATIC ${_stem}.pb.cc ${_stem}.grpc.pb.cc)
target_include_directories(frametree_bench_echo_proto PUBLIC ${_gen})
target_link_libraries(frametree_bench_echo_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
frametree_target_options(frametree_bench_echo_proto)

add_executable(frametree-load
  load_main.cc calls.cc chain.cc child_process.cc durable_workload.cc echo_server.cc group_log.cc
  loops.cc mixed_workload.cc repeats.cc scale_tree.cc scale_workload.cc server_process.cc stats.cc
  watch_workload.cc workloads.cc)
target_include_directories(frametree-load PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(frametree-load PRIVATE
  frametree_bench_echo_proto frametree::client frametree::proto gRPC::grpc++
  nlohmann_json::nlohmann_json
  frametree::watch_hub absl::flags absl::flags_parse absl::strings absl::synchronization
  absl::time)
frametree_target_options(frametree-load)
frametree_binary(frametree-load)

# Tests of the bench tools (built and run with -DFRAMETREE_BUILD_TESTS=ON and
# -DFRAMETREE_BUILD_BENCHMARKS=ON): the echo server's fan-out through its raw methods.
if(FRAMETREE_BUILD_TESTS)
  find_program(FRAMETREE_SYSTEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH REQUIRED)
  add_test(NAME bench.echo_server_fan_out
    COMMAND ${FRAMETREE_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/echo_server_test.py
      $<TARGET_FILE:frametree-load>)
  set_tests_properties(bench.echo_server_fan_out PROPERTIES
    ENVIRONMENT "PYTHONDONTWRITEBYTECODE=1" TIMEOUT 120)
  # The scale report's criteria, on made-up runs; and a small scale run against the server.
  add_test(NAME bench.scale_report
    COMMAND ${FRAMETREE_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/scale_report_test.py)
  add_test(NAME bench.scale_small_run
    COMMAND ${FRAMETREE_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/scale_run_test.py
      $<TARGET_FILE:frametree-load> $<TARGET_FILE:frametree-server>)
  set_tests_properties(bench.scale_report bench.scale_small_run PROPERTIES
    ENVIRONMENT "PYTHONDONTWRITEBYTECODE=1" TIMEOUT 300)
endif()
