find_package(gRPC CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(yaml-cpp REQUIRED)

# The client library users link: channels, typed calls returning core types, watches.
add_library(frametree_client STATIC
  call_context.cc channel.cc client.cc connection_flags.cc mirror.cc mirror_follower.cc mirror_stream.cc watch.cc)
add_library(frametree::client ALIAS frametree_client)
target_include_directories(frametree_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(frametree_client PUBLIC
  frametree::tree frametree::wire frametree::proto gRPC::grpc++ absl::time absl::synchronization
  absl::cord
  absl::status absl::statusor)
frametree_target_options(frametree_client)

# The CLI.
add_executable(frametree
  cli_apply.cc
  cli_common.cc
  cli_compose.cc
  cli_delete.cc
  cli_format.cc
  cli_get.cc
  cli_health.cc
  cli_load.cc
  cli_lookup.cc
  cli_main.cc
  cli_mirror.cc
  cli_put.cc
  cli_stats.cc
  cli_tree.cc
  cli_watch.cc)
target_link_libraries(frametree PRIVATE
  frametree::client absl::flags absl::flags_parse absl::flags_usage absl::flags_reflection
  absl::str_format nlohmann_json::nlohmann_json)
# yaml-cpp is linked statically when Debian's archive is there, so that the runtime image needs
# no extra package (the container's HEALTHCHECK runs this binary).
find_library(FRAMETREE_YAML_CPP_STATIC NAMES libyaml-cpp.a)
if(FRAMETREE_YAML_CPP_STATIC)
  target_link_libraries(frametree PRIVATE ${FRAMETREE_YAML_CPP_STATIC})
  target_include_directories(frametree PRIVATE
    $<TARGET_PROPERTY:yaml-cpp,INTERFACE_INCLUDE_DIRECTORIES>)
else()
  target_link_libraries(frametree PRIVATE yaml-cpp)
endif()
frametree_target_options(frametree)
frametree_binary(frametree)

# The README's example program: put a small tree, look a transform up, apply it to a point.
add_executable(frametree-example examples/lookup_example.cc)
target_link_libraries(frametree-example PRIVATE frametree::client)
frametree_target_options(frametree-example)
frametree_binary(frametree-example)

# The README's mirror example: a copy of the tree in the process, read-your-write, a lookup.
add_executable(frametree-mirror-example examples/mirror_example.cc)
target_link_libraries(frametree-mirror-example PRIVATE frametree::client)
frametree_target_options(frametree-mirror-example)
frametree_binary(frametree-mirror-example)
