# A stand-in of the project's targets, linked as the project links them, plus the one link that
# VIOLATION names; tests/lint/CMakeLists.txt configures it and expects the layering check to
# refuse each violation, and to accept the project's own shape.
cmake_minimum_required(VERSION 3.25)
project(frametree_layering_fixture NONE)
include(${CMAKE_CURRENT_SOURCE_DIR}/../../../cmake/FrametreeLayering.cmake)

add_library(protobuf::libprotobuf INTERFACE IMPORTED)
add_library(gRPC::grpc++ INTERFACE IMPORTED)
set_target_properties(gRPC::grpc++ PROPERTIES INTERFACE_LINK_LIBRARIES protobuf::libprotobuf)
foreach(t math tree proto wire store watch_hub server_lib client)
  add_library(frametree_${t} INTERFACE)
endforeach()
add_library(frametree::math ALIAS frametree_math)
add_library(frametree::tree ALIAS frametree_tree)
target_link_libraries(frametree_tree INTERFACE frametree::math)
target_link_libraries(frametree_proto INTERFACE gRPC::grpc++)
target_link_libraries(frametree_wire INTERFACE frametree::tree frametree_proto)
target_link_libraries(frametree_store INTERFACE frametree::tree)
target_link_libraries(frametree_server_lib INTERFACE frametree_wire frametree_store frametree_watch_hub)
target_link_libraries(frametree_client INTERFACE frametree_wire)

if(VIOLATION STREQUAL "math_links_tree")
  target_link_libraries(frametree_math INTERFACE frametree::tree)
elseif(VIOLATION STREQUAL "tree_links_protobuf")
  # Through a library in between, by a link-only dependency.
  add_library(frametree_between INTERFACE)
  target_link_libraries(frametree_between INTERFACE $<LINK_ONLY:protobuf::libprotobuf>)
  target_link_libraries(frametree_tree INTERFACE frametree_between)
elseif(VIOLATION STREQUAL "math_links_grpc")
  target_link_libraries(frametree_math INTERFACE gRPC::grpc++)
elseif(VIOLATION STREQUAL "client_links_server")
  target_link_libraries(frametree_client INTERFACE frametree_server_lib)
elseif(NOT VIOLATION STREQUAL "none")
  message(FATAL_ERROR "unknown VIOLATION '${VIOLATION}'")
endif()

frametree_check_layering()
message(STATUS "layering: accepted")
