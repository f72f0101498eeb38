# Protobuf + gRPC code generation. Generated files land under this directory's binary dir
# mirroring their proto package path, so users write
#   #include "frametree/v1/frametree.grpc.pb.h"
#   #include "grpc/health/v1/health.grpc.pb.h"
# (CMake's protobuf_generate() cannot place an out-of-tree .proto such as health.proto at its
# import path, so the commands are spelled out here.)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_program(FRAMETREE_GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
# grpc.health.v1 for clients (the CLI's `health`); Debian's grpc-proto package ships it.
find_path(FRAMETREE_GRPC_PROTO_DIR grpc/health/v1/health.proto PATHS /usr/share/grpc-proto REQUIRED)

set(_out ${CMAKE_CURRENT_BINARY_DIR})
set(_generated)
# frametree_proto_generate(<import root> <path relative to it>...)
function(frametree_proto_generate root)
  foreach(rel ${ARGN})
    string(REGEX REPLACE "\\.proto$" "" stem "${rel}")
    set(outs ${_out}/${stem}.pb.h ${_out}/${stem}.pb.cc ${_out}/${stem}.grpc.pb.h ${_out}/${stem}.grpc.pb.cc)
    add_custom_command(
      OUTPUT ${outs}
      COMMAND protobuf::protoc
        --cpp_out=${_out} --grpc_out=${_out}
        --plugin=protoc-gen-grpc=${FRAMETREE_GRPC_CPP_PLUGIN}
        -I ${CMAKE_CURRENT_SOURCE_DIR} -I ${FRAMETREE_GRPC_PROTO_DIR} -I ${Protobuf_INCLUDE_DIRS}
        ${root}/${rel}
      DEPENDS ${root}/${rel} protobuf::protoc
      COMMENT "protoc ${rel}"
      VERBATIM)
    list(APPEND _generated ${outs})
  endforeach()
  set(_generated ${_generated} PARENT_SCOPE)
endfunction()

frametree_proto_generate(${CMAKE_CURRENT_SOURCE_DIR} frametree/v1/frametree.proto google/rpc/status.proto)
frametree_proto_generate(${FRAMETREE_GRPC_PROTO_DIR} grpc/health/v1/health.proto)

add_library(frametree_proto STATIC ${_generated})
add_library(frametree::proto ALIAS frametree_proto)
target_link_libraries(frametree_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
# The stubs compile with every warning; their users see them as system headers, because clang's
# -Woverloaded-virtual fires where a raw-method base (WatchTransform) hides the typed one, which
# is how gRPC generates them.
target_include_directories(frametree_proto PRIVATE ${_out})
target_include_directories(frametree_proto SYSTEM INTERFACE ${_out})
frametree_target_options(frametree_proto)

# The .proto files, for the Python interop tests (grpc_tools.protoc at test time).
set(FRAMETREE_PROTO_IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} ${FRAMETREE_GRPC_PROTO_DIR}
  CACHE INTERNAL "import path of frametree's protos")

# etcd v3.4's API subset (proto/etcd/, packages etcdserverpb and mvccpb), for the etcd store.
set(_generated)
frametree_proto_generate(${CMAKE_CURRENT_SOURCE_DIR} etcd/kv.proto etcd/rpc.proto)
add_library(frametree_etcd_proto STATIC ${_generated})
add_library(frametree::etcd_proto ALIAS frametree_etcd_proto)
target_link_libraries(frametree_etcd_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(frametree_etcd_proto PUBLIC ${_out})
frametree_target_options(frametree_etcd_proto)
