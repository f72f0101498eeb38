// The Python result types of frametree.results (and frametree.Transform) made from the C++
// client's results, for frametree._mirror. The classes are frozen dataclasses with slots: an
// instance is allocated and its slots are filled directly (object.__setattr__'s path, without
// calling the dataclass's __init__), so that a lookup's answer costs a few allocations.
#ifndef FRAMETREE_PYTHON_PY_RESULTS_H_
#define FRAMETREE_PYTHON_PY_RESULTS_H_

#include <pybind11/pybind11.h>

#include <cstdint>

#include "client/client.h"

namespace frametree::python {

namespace py = pybind11;

// The classes the results are made of, given once by frametree/mirror.py.
struct ResultTypes {
  py::object transform;  // frametree.Transform
  py::object lookup_result;
  py::object frame_info;
  py::object frame_list;
  py::object frame_at;
  py::object transform_result;
  py::object apply_result;
  py::object lookup_batch_result;
};

// Set by _mirror.set_result_types; ValueError from the makers below when unset.
void SetResultTypes(ResultTypes types);
const ResultTypes& Types();

// A new instance of `cls` (a slots class) with these attributes, set without __init__.
py::object MakeSlots(const py::object& cls,
                     std::initializer_list<std::pair<PyObject*, PyObject*>> fields);

py::object MakeTransform(const RigidTransform& X);
// `source_time_ns`: what a time-travel lookup asked for the source (the Client reports it).
py::object MakeLookupResult(const LookupResult& r, const std::optional<TimeNs>& source_time_ns);
py::object MakeFrameInfo(const FrameInfo& f);

}  // namespace frametree::python

#endif  // FRAMETREE_PYTHON_PY_RESULTS_H_
