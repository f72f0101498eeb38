#include "py_arrays.h"

#include <string>

namespace frametree::python {

std::string ShapeString(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) {
    if (i > 0) s += ", ";
    s += std::to_string(a.shape(i));
  }
  if (a.ndim() == 1) s += ",";
  return s + ")";
}

DoubleArray ToDoubleArray(py::handle obj, const char* name) {
  if (obj.is_none())
    throw py::type_error(std::string(name) + " must be an array of numbers, got None");
  DoubleArray a = DoubleArray::ensure(obj);
  if (!a) {
    PyErr_Clear();
    throw py::type_error(std::string(name) + " must be an array of numbers, got " +
                         std::string(py::str(py::type::handle_of(obj).attr("__name__"))));
  }
  return a;
}

template <std::size_t N>
std::array<double, N> ReadFixed(py::handle obj, const char* name) {
  DoubleArray a = ToDoubleArray(obj, name);
  if (a.ndim() != 1 || a.shape(0) != static_cast<py::ssize_t>(N)) {
    throw py::value_error(std::string(name) + " must have shape (" + std::to_string(N) +
                          ",), got " + ShapeString(a));
  }
  std::array<double, N> out;
  const double* p = a.data();
  for (std::size_t i = 0; i < N; ++i) out[i] = p[i];
  return out;
}
template std::array<double, 3> ReadFixed<3>(py::handle, const char*);
template std::array<double, 4> ReadFixed<4>(py::handle, const char*);
template std::array<double, 8> ReadFixed<8>(py::handle, const char*);

void CheckQuaternionOrder(const std::string& order, const char* name) {
  if (order != "wxyz" && order != "xyzw") {
    throw py::value_error(std::string(name) + " must be \"wxyz\" or \"xyzw\", got \"" + order +
                          "\"");
  }
}

Vector3 ReadVector3(py::handle obj, const char* name) {
  const auto v = ReadFixed<3>(obj, name);
  return {v[0], v[1], v[2]};
}

Quaternion ReadQuaternion(py::handle obj, const char* name, const std::string& order) {
  CheckQuaternionOrder(order);
  const auto q = ReadFixed<4>(obj, name);
  if (order == "xyzw") return Quaternion(q[3], q[0], q[1], q[2]);
  return Quaternion(q[0], q[1], q[2], q[3]);
}

Matrix4 ReadMatrix4(py::handle obj, const char* name) {
  DoubleArray a = ToDoubleArray(obj, name);
  if (a.ndim() != 2 || a.shape(1) != 4 || (a.shape(0) != 4 && a.shape(0) != 3)) {
    throw py::value_error(std::string(name) + " must have shape (4, 4) or (3, 4), got " +
                          ShapeString(a));
  }
  Matrix4 m{};
  const double* p = a.data();
  for (int r = 0; r < a.shape(0); ++r) {
    for (int c = 0; c < 4; ++c) m[r][c] = p[4 * r + c];
  }
  if (a.shape(0) == 3) m[3] = {0, 0, 0, 1};
  return m;
}

Points ReadPoints(py::handle obj, const char* name) {
  Points out;
  out.array = ToDoubleArray(obj, name);
  const py::array& a = out.array;
  if (a.ndim() == 1 && a.shape(0) == 3) {
    out.single = true;
    out.count = 1;
  } else if (a.ndim() == 2 && a.shape(1) == 3) {
    out.count = static_cast<std::size_t>(a.shape(0));
  } else {
    throw py::value_error(std::string(name) + " must have shape (N, 3) or (3,), got " +
                          ShapeString(a));
  }
  return out;
}

py::array_t<double> MakeArray(std::initializer_list<double> values) {
  py::array_t<double> a(static_cast<py::ssize_t>(values.size()));
  double* p = a.mutable_data();
  for (double v : values) *p++ = v;
  return a;
}

py::array_t<double> MakeVector3(const Vector3& v) { return MakeArray({v.x, v.y, v.z}); }

py::array_t<double> MakeQuaternion(const Quaternion& q, const std::string& order) {
  CheckQuaternionOrder(order);
  if (order == "xyzw") return MakeArray({q.x(), q.y(), q.z(), q.w()});
  return MakeArray({q.w(), q.x(), q.y(), q.z()});
}

py::array_t<double> MakeMatrix4(const Matrix4& m) {
  py::array_t<double> a({4, 4});
  double* p = a.mutable_data();
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) *p++ = m[r][c];
  }
  return a;
}

py::array_t<double> MakePointsLike(const Points& in) {
  if (in.single) return py::array_t<double>(3);
  return py::array_t<double>({static_cast<py::ssize_t>(in.count), py::ssize_t{3}});
}

}  // namespace frametree::python
