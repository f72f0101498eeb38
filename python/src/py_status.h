// Errors of the C++ engine as Python exceptions. A failed absl::Status becomes the exception
// frametree.errors.from_status(code, message, detail) makes: the same class and fields a
// frametree.Client raises for the same error from the server. from_status is looked up at the
// time of the error; without frametree.errors (a package assembled without it) RuntimeError
// is raised with the code name and the message.
#ifndef FRAMETREE_PYTHON_PY_STATUS_H_
#define FRAMETREE_PYTHON_PY_STATUS_H_

#include <pybind11/pybind11.h>

#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace frametree::python {

namespace py = pybind11;

// Throws the exception for `status` (precondition: !status.ok()). `detail`: a serialized
// frametree.v1.ErrorDetail, or none.
[[noreturn]] void RaiseStatus(const absl::Status& status,
                              const std::optional<std::string>& detail = std::nullopt);

// Throws ValueError with the status's message: the math's factories, whose only errors are
// values a caller passed (a non-unit quaternion, a matrix that is not a rotation).
[[noreturn]] void RaiseValueError(const absl::Status& status);

template <typename T>
T ValueOrRaise(absl::StatusOr<T> v) {
  if (!v.ok()) RaiseStatus(v.status());
  return *std::move(v);
}
template <typename T>
T ValueOrValueError(absl::StatusOr<T> v) {
  if (!v.ok()) RaiseValueError(v.status());
  return *std::move(v);
}

}  // namespace frametree::python

#endif  // FRAMETREE_PYTHON_PY_STATUS_H_
