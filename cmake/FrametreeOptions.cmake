# Compiler options shared by every frametree target. Generated code (protobuf/gRPC stubs) gets
# the same warnings: it compiles clean with them.

if(FRAMETREE_SANITIZE AND FRAMETREE_TSAN)
  message(FATAL_ERROR "FRAMETREE_SANITIZE and FRAMETREE_TSAN are exclusive")
endif()
if(FRAMETREE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()
if(FRAMETREE_TSAN)
  # GCC 12 fails on an atomic fence in a system header (-Wtsan, an error under -Werror).
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "FRAMETREE_TSAN needs clang (CXX=clang++; scripts/test --tsan)")
  endif()
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()
if(FRAMETREE_TSAN_PLANTED_RACE AND NOT FRAMETREE_TSAN)
  message(FATAL_ERROR "FRAMETREE_TSAN_PLANTED_RACE is a check of the TSan suite: needs FRAMETREE_TSAN")
endif()

find_program(FRAMETREE_CCACHE ccache)
if(FRAMETREE_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${FRAMETREE_CCACHE}")
endif()

# frametree_target_options(<target>): warnings as errors on our own code.
function(frametree_target_options target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Werror)
endfunction()

# frametree_binary(<target>): the user-facing binaries (frametree-server, frametree,
# frametree-vectors) land at the top of the build directory.
function(frametree_binary target)
  set_target_properties(${target} PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}")
endfunction()
