#include "py_status.h"

#include <string>

namespace frametree::python {

void RaiseStatus(const absl::Status& status, const std::optional<std::string>& detail) {
  const int code = static_cast<int>(status.code());
  const std::string message(status.message());
  py::object from_status;
  try {
    from_status = py::module_::import("frametree.errors").attr("from_status");
  } catch (py::error_already_set& e) {
    if (!e.matches(PyExc_ImportError)) throw;
    throw std::runtime_error(absl::StatusCodeToString(status.code()) + ": " + message);
  }
  py::object payload = detail ? py::object(py::bytes(*detail)) : py::object(py::none());
  py::object exc = from_status(code, message, payload);
  PyErr_SetObject(reinterpret_cast<PyObject*>(Py_TYPE(exc.ptr())), exc.ptr());
  throw py::error_already_set();
}

void RaiseValueError(const absl::Status& status) {
  throw py::value_error(std::string(status.message()));
}

}  // namespace frametree::python
