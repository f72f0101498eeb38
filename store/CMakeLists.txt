find_package(SQLite3 REQUIRED)
# zlib's crc32() checksums the SQLite log rows (Debian's zlib1g-dev).
find_package(ZLIB REQUIRED)

# Durability: the store interfaces, the in-memory store, the embedded SQLite store and the write
# queue both the server and the replicated store commit through. Knows core types, not gRPC.
add_library(frametree_store STATIC frame_record_codec.cc sqlite_log_images.cc sqlite_open.cc
  sqlite_checkpointer.cc sqlite_store.cc store.cc write_job.cc write_queue.cc)
add_library(frametree::store ALIAS frametree_store)
target_include_directories(frametree_store PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(frametree_store PUBLIC frametree::tree SQLite::SQLite3 absl::flat_hash_set
  absl::status absl::statusor absl::strings absl::str_format absl::span absl::synchronization
  absl::time)
target_link_libraries(frametree_store PRIVATE ZLIB::ZLIB)
frametree_target_options(frametree_store)

# The replicated store on etcd v3 (etcd_store.h): core + etcd's API subset + gRPC. The server
# links it; frametree::store itself stays free of gRPC and protobuf.
add_library(frametree_store_etcd STATIC etcd_load.cc etcd_spec.cc etcd_staging.cc
  etcd_store.cc etcd_values.cc)
add_library(frametree::store_etcd ALIAS frametree_store_etcd)
target_include_directories(frametree_store_etcd PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(frametree_store_etcd PUBLIC frametree::store frametree::etcd_proto
  absl::cleanup absl::status absl::statusor absl::strings absl::str_format absl::synchronization
  absl::time)
frametree_target_options(frametree_store_etcd)
