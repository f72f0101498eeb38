# FRAMETREE_BUILD_PYTHON: defaults to ON when /usr/bin/python3 (Debian's, with numpy) and
# pybind11 are found, OFF under FRAMETREE_SANITIZE / FRAMETREE_TSAN. Asking for it explicitly
# when they are missing is an error.

# Debian's interpreter, never the first python3 on PATH (it may lack numpy and grpc).
if(NOT Python_EXECUTABLE)
  set(Python_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "the interpreter the Python package is for")
endif()

set(_frametree_python_default OFF)
if(NOT FRAMETREE_SANITIZE AND NOT FRAMETREE_TSAN)
  find_package(Python 3.9 COMPONENTS Interpreter Development.Module NumPy QUIET)
  if(Python_FOUND AND Python_NumPy_FOUND)
    find_package(pybind11 2.6 CONFIG QUIET)
    if(pybind11_FOUND)
      set(_frametree_python_default ON)
    endif()
  endif()
endif()
option(FRAMETREE_BUILD_PYTHON "Build the Python package (python/: pybind11 + numpy)"
  ${_frametree_python_default})

if(FRAMETREE_BUILD_PYTHON)
  if(FRAMETREE_SANITIZE OR FRAMETREE_TSAN)
    message(FATAL_ERROR "FRAMETREE_BUILD_PYTHON: a sanitized extension cannot load into "
                        "Debian's python3; configure with -DFRAMETREE_BUILD_PYTHON=OFF")
  endif()
  find_package(Python 3.9 COMPONENTS Interpreter Development.Module NumPy REQUIRED)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 2.6 CONFIG REQUIRED)
endif()
