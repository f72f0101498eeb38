# The Python package `frametree`, assembled at <build>/python/frametree/ so that tests and
# benchmarks run with PYTHONPATH=<build>/python:
#   - frametree.core     pybind11 over the core (math and tree): no gRPC, no Protobuf
#   - frametree._mirror  pybind11 over the C++ Mirror (client/mirror.h)
#   - python/frametree/*.py copied as they are
#   - frametree/v1/*_pb2*.py generated from proto/ (gen_protos.py; never committed)
# `cmake --build <build> --target frametree_python` builds only this (and what it links);
# setup.py uses that target.

# The static libraries the extensions link are built as position-independent code.
set_target_properties(frametree_math frametree_tree frametree_proto frametree_wire
  frametree_client PROPERTIES POSITION_INDEPENDENT_CODE ON)

set(FRAMETREE_PYTHON_DIR ${CMAKE_BINARY_DIR}/python)
set(_pkg ${FRAMETREE_PYTHON_DIR}/frametree)

# frametree.core
pybind11_add_module(frametree_py_core MODULE NO_EXTRAS src/core_module.cc src/core_math.cc
  src/core_tree.cc src/py_status.cc src/py_arrays.cc src/py_tree_args.cc)
target_link_libraries(frametree_py_core PRIVATE frametree::tree Python::NumPy)
target_include_directories(frametree_py_core PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
set_target_properties(frametree_py_core PROPERTIES OUTPUT_NAME core
  LIBRARY_OUTPUT_DIRECTORY ${_pkg})
frametree_target_options(frametree_py_core)

# frametree._mirror
pybind11_add_module(frametree_py_mirror MODULE NO_EXTRAS src/mirror_module.cc src/py_status.cc
  src/py_arrays.cc src/py_tree_args.cc src/py_results.cc)
target_link_libraries(frametree_py_mirror PRIVATE frametree::client Python::NumPy)
target_include_directories(frametree_py_mirror PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
set_target_properties(frametree_py_mirror PROPERTIES OUTPUT_NAME _mirror
  LIBRARY_OUTPUT_DIRECTORY ${_pkg})
frametree_target_options(frametree_py_mirror)

# The pure-Python sources, copied (re-globbed at build time when files are added).
file(GLOB _py_sources CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}
  ${CMAKE_CURRENT_SOURCE_DIR}/frametree/*.py ${CMAKE_CURRENT_SOURCE_DIR}/frametree/py.typed
  ${CMAKE_CURRENT_SOURCE_DIR}/frametree/*.pyi)
set(_py_copies)
foreach(rel ${_py_sources})
  add_custom_command(OUTPUT ${FRAMETREE_PYTHON_DIR}/${rel}
    COMMAND ${CMAKE_COMMAND} -E copy_if_different ${CMAKE_CURRENT_SOURCE_DIR}/${rel}
      ${FRAMETREE_PYTHON_DIR}/${rel}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${rel}
    COMMENT "python/${rel}" VERBATIM)
  list(APPEND _py_copies ${FRAMETREE_PYTHON_DIR}/${rel})
endforeach()

# frametree/v1: the Protobuf and gRPC stubs.
find_program(FRAMETREE_GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED)
set(_v1 ${_pkg}/v1)
set(_v1_outs ${_v1}/__init__.py ${_v1}/frametree_pb2.py ${_v1}/frametree_pb2_grpc.py
  ${_v1}/status_pb2.py ${_v1}/health_pb2.py ${_v1}/health_pb2_grpc.py)
add_custom_command(OUTPUT ${_v1_outs}
  COMMAND ${Python_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/gen_protos.py
    --out ${FRAMETREE_PYTHON_DIR} --proto-dir ${PROJECT_SOURCE_DIR}/proto
    --health-dir ${FRAMETREE_GRPC_PROTO_DIR} --protoc ${Protobuf_PROTOC_EXECUTABLE}
    --plugin ${FRAMETREE_GRPC_PYTHON_PLUGIN}
  COMMAND ${CMAKE_COMMAND} -E touch ${_v1_outs}
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/gen_protos.py
    ${PROJECT_SOURCE_DIR}/proto/frametree/v1/frametree.proto
    ${PROJECT_SOURCE_DIR}/proto/google/rpc/status.proto
  COMMENT "Python stubs of frametree.v1" VERBATIM)

add_custom_target(frametree_python ALL DEPENDS ${_py_copies} ${_v1_outs})
add_dependencies(frametree_python frametree_py_core frametree_py_mirror)

# The tests: every python/tests/test_*.py is one ctest python.<stem> (re-run cmake after adding
# a file). pytest exits 5 when it collected nothing; a module skipped as a whole (pytest.skip
# at module level, allow_module_level) exits 77 through conftest.py, which ctest reports as
# skipped.
if(FRAMETREE_BUILD_TESTS)
  file(GLOB _py_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/test_*.py)
  foreach(test_file ${_py_tests})
    get_filename_component(stem ${test_file} NAME_WE)
    add_test(NAME python.${stem}
      COMMAND ${Python_EXECUTABLE} -m pytest -q -rs -p no:cacheprovider ${test_file}
      WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/tests)
    set_tests_properties(python.${stem} PROPERTIES
      ENVIRONMENT "PYTHONPATH=${FRAMETREE_PYTHON_DIR};FRAMETREE_BUILD_DIR=${CMAKE_BINARY_DIR};PYTHONDONTWRITEBYTECODE=1"
      SKIP_RETURN_CODE 77 TIMEOUT 300 LABELS python)
  endforeach()
  if(TEST python.test_install)
    set_tests_properties(python.test_install PROPERTIES TIMEOUT 600 RUN_SERIAL ON)
  endif()
endif()
