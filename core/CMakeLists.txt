# The core: the dual-quaternion mathematics (math/, frametree::math) and the frame tree built on
# it (tree/, frametree::tree). C++20 and Abseil only: no gRPC, no Protobuf.
add_subdirectory(math)
add_subdirectory(tree)
