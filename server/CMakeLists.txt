find_package(gRPC CONFIG REQUIRED)
find_package(OpenSSL REQUIRED)  # SHA-256 of bearer tokens (libcrypto, which gRPC links too)

# The registry of watch streams and its fan-out threads: absl only (no gRPC), so that the
# ThreadSanitizer suite tests it, and the load generator's baseline fans out with it.
add_library(frametree_watch_hub STATIC fan_out_pool.cc watch_hub.cc)
add_library(frametree::watch_hub ALIAS frametree_watch_hub)
target_include_directories(frametree_watch_hub PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(frametree_watch_hub PUBLIC absl::status absl::strings absl::synchronization)
frametree_target_options(frametree_watch_hub)

# The service and the server assembly (the wire <-> core conversions live in frametree::wire);
# linked by the binary and by the service tests.
add_library(frametree_server_lib STATIC
  auth.cc
  compose_term.cc
  get_frame.cc
  handlers_read.cc
  handlers_watch.cc
  handlers_write.cc
  list_frames.cc
  listing.cc
  log.cc
  memory_trim.cc
  mirror_feed.cc
  page_token.cc
  protobuf_log.cc
  request_auth.cc
  request_parse_errors.cc
  run_apply.cc
  run_compose.cc
  run_lookup_batch.cc
  server.cc
  service.cc
  stats.cc
  revision_waiters.cc
  watchers.cc
  write_errors.cc
  write_path.cc)
add_library(frametree::server ALIAS frametree_server_lib)
target_include_directories(frametree_server_lib PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(frametree_server_lib PUBLIC
  frametree::tree frametree::wire frametree::store frametree::store_etcd frametree::proto
  frametree::watch_hub
  gRPC::grpc++ gRPC::grpc++_reflection OpenSSL::Crypto
  absl::flat_hash_map absl::status absl::statusor absl::strings absl::time absl::synchronization)
frametree_target_options(frametree_server_lib)

add_executable(frametree-server server_main.cc)
target_link_libraries(frametree-server PRIVATE
  frametree::server absl::flags absl::flags_parse absl::flags_usage)
frametree_target_options(frametree-server)
frametree_binary(frametree-server)
