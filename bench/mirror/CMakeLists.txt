# The process-level mirror benchmarks (bench/mirror/mirror_processes.py, scripts/bench --only
# mirror): a process holding a Mirror, and the loader of its tree and writes.
find_package(gRPC CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

add_executable(frametree-mirror-process mirror_process.cc)
target_link_libraries(frametree-mirror-process PRIVATE
  frametree::client nlohmann_json::nlohmann_json absl::flags absl::flags_parse absl::strings
  absl::time)
frametree_target_options(frametree-mirror-process)

add_executable(frametree-mirror-load mirror_load.cc)
target_include_directories(frametree-mirror-load PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(frametree-mirror-load PRIVATE
  frametree::proto gRPC::grpc++ nlohmann_json::nlohmann_json absl::flags absl::flags_parse
  absl::strings absl::time)
frametree_target_options(frametree-mirror-load)
