cmake_minimum_required(VERSION 3.25)
project(frametree VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(FRAMETREE_BUILD_TESTS "Build the test suite" ON)
option(FRAMETREE_BUILD_BENCHMARKS "Build the benchmarks (bench/)" OFF)
option(FRAMETREE_BUILD_FUZZERS "Build the libFuzzer targets (needs clang)" OFF)
option(FRAMETREE_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(FRAMETREE_TSAN "Build with ThreadSanitizer (clang; the tests labelled tsan)" OFF)
option(FRAMETREE_TSAN_PLANTED_RACE
  "With FRAMETREE_TSAN: leave out the acquire of a recycled snapshot, a race the suite must catch" OFF)

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(FrametreeOptions)

find_package(absl REQUIRED)

add_subdirectory(core)
add_subdirectory(store)
add_subdirectory(proto)
add_subdirectory(wire)
add_subdirectory(server)
add_subdirectory(client)

if(FRAMETREE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
# The Python package (python/): frametree.core and frametree._mirror (pybind11) and the package
# assembled at <build>/python/frametree. On by default when Debian's pybind11 and numpy are
# there; off under the sanitizers (an ASan/TSan extension cannot load into Debian's python3).
include(FrametreePython)
if(FRAMETREE_BUILD_PYTHON)
  add_subdirectory(python)
endif()
# frametree-web, the page and the Foxglove protocol (web/; after tests/: it adds web.* tests).
option(FRAMETREE_BUILD_WEB "Build frametree-web (web/) when its libraries are found" ON)
if(FRAMETREE_BUILD_WEB)
  add_subdirectory(web)
endif()
if(FRAMETREE_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
if(FRAMETREE_BUILD_FUZZERS)
  add_subdirectory(tests/fuzz)
endif()

# What may depend on what (docs/architecture.md), checked on every configure.
include(FrametreeLayering)
frametree_check_layering()
