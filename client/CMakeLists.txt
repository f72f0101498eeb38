find_package(gRPC CONFIG REQUIRED)

# The client library users link: channels, typed calls returning core types.
add_library(frametree_client STATIC channel.cc)
add_library(frametree::client ALIAS frametree_client)
target_include_directories(frametree_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(frametree_client PUBLIC frametree::core frametree::proto gRPC::grpc++ absl::time)
frametree_target_options(frametree_client)

# The CLI.
add_executable(frametree cli_main.cc)
target_link_libraries(frametree PRIVATE
  frametree::client absl::flags absl::flags_parse absl::flags_usage absl::str_format)
frametree_target_options(frametree)
frametree_binary(frametree)
