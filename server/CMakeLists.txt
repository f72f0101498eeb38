find_package(gRPC CONFIG REQUIRED)
find_package(OpenSSL REQUIRED)  # SHA-256 of bearer tokens (libcrypto, which gRPC links too)

# The service, its wire <-> core conversions and the server assembly; linked by the binary and
# by the service tests.
add_library(frametree_server_lib STATIC
  auth.cc
  convert.cc
  errors.cc
  log.cc
  server.cc
  service.cc
  revision_waiters.cc
  write_path.cc)
add_library(frametree::server ALIAS frametree_server_lib)
target_include_directories(frametree_server_lib PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(frametree_server_lib PUBLIC
  frametree::core frametree::store frametree::store_etcd frametree::proto
  gRPC::grpc++ gRPC::grpc++_reflection OpenSSL::Crypto
  absl::flat_hash_map absl::status absl::statusor absl::strings absl::time absl::synchronization)
frametree_target_options(frametree_server_lib)

add_executable(frametree-server server_main.cc)
target_link_libraries(frametree-server PRIVATE
  frametree::server absl::flags absl::flags_parse absl::flags_usage)
frametree_target_options(frametree-server)
frametree_binary(frametree-server)
# The server allocates through tcmalloc (gperftools' minimal library, Debian's
# libtcmalloc-minimal4): glibc's malloc and free were ~7% of the durable server's time even after
# PutFrames moved onto an arena; against glibc's, tcmalloc measured 1.09-1.14x durable updates/s
# with batches of 100 and 1.04-1.16x single-frame calls/s in two paired runs (BENCHMARKS.md).
# jemalloc measured 0.85x tcmalloc's batches. Not under the sanitizers, which bring their own.
if(NOT FRAMETREE_SANITIZE AND NOT FRAMETREE_TSAN)
  find_library(FRAMETREE_TCMALLOC_MINIMAL tcmalloc_minimal REQUIRED)
  target_link_libraries(frametree-server PRIVATE -Wl,--no-as-needed ${FRAMETREE_TCMALLOC_MINIMAL}
                                                 -Wl,--as-needed)
endif()
