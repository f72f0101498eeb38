# frametree_wire: every conversion between the Protobuf messages and the core's types, and the
# checks of what a request carries; linked by the server and by the client. It depends on the
# core and the generated proto code only (gRPC for grpc::Status at the edge).
find_package(gRPC CONFIG REQUIRED)

add_library(frametree_wire STATIC
  error_detail.cc
  frame_record.cc
  grpc_status.cc
  lookup.cc
  overflow.cc
  packed.cc
  run_lookup.cc
  time.cc
  transform.cc
  write_batch.cc)
add_library(frametree::wire ALIAS frametree_wire)
target_include_directories(frametree_wire PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(frametree_wire PUBLIC
  frametree::tree frametree::proto gRPC::grpc++ absl::cord absl::status absl::statusor
  absl::strings)
frametree_target_options(frametree_wire)
