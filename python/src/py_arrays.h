// numpy in and out for the bindings: fixed-size vectors, matrices and (N, 3) point arrays.
// Inputs are anything numpy converts (float64, float32, integers; C or Fortran order; lists);
// a wrong shape raises ValueError naming the argument and the shape it had.
#ifndef FRAMETREE_PYTHON_PY_ARRAYS_H_
#define FRAMETREE_PYTHON_PY_ARRAYS_H_

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <array>
#include <cstddef>
#include <string>

#include "frametree/core/quaternion.h"
#include "frametree/core/rigid_transform.h"
#include "frametree/core/vector3.h"

namespace frametree::python {

namespace py = pybind11;

// A C-contiguous float64 array (a copy only when the input is not one already).
using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

// "(5, 2)" for an array of that shape.
std::string ShapeString(const py::array& a);

// `obj` as a C-contiguous float64 array; TypeError naming `name` if numpy cannot convert it.
DoubleArray ToDoubleArray(py::handle obj, const char* name);

// Exactly N values in shape (N,), else ValueError "<name> must have shape (N,), got (...)".
template <std::size_t N>
std::array<double, N> ReadFixed(py::handle obj, const char* name);

Vector3 ReadVector3(py::handle obj, const char* name);
// A quaternion given as 4 values in `order` ("wxyz" or "xyzw"; ValueError otherwise).
Quaternion ReadQuaternion(py::handle obj, const char* name, const std::string& order = "wxyz");
// A (4, 4) or (3, 4) matrix [R | t] (row-major semantics, any memory order).
Matrix4 ReadMatrix4(py::handle obj, const char* name);

// An (N, 3) array of points or vectors, or a single one of shape (3,). `single` tells which.
struct Points {
  DoubleArray array;
  std::size_t count = 0;
  bool single = false;
};
Points ReadPoints(py::handle obj, const char* name);

// New float64 arrays.
py::array_t<double> MakeArray(std::initializer_list<double> values);
py::array_t<double> MakeVector3(const Vector3& v);
py::array_t<double> MakeQuaternion(const Quaternion& q, const std::string& order = "wxyz");
py::array_t<double> MakeMatrix4(const Matrix4& m);
// An output of the same shape as `in` ((N, 3) or (3,)), uninitialised.
py::array_t<double> MakePointsLike(const Points& in);

// Whether `order` is "wxyz" or "xyzw"; ValueError naming `name` otherwise.
void CheckQuaternionOrder(const std::string& order, const char* name = "order");

}  // namespace frametree::python

#endif  // FRAMETREE_PYTHON_PY_ARRAYS_H_
