// FrameTree, Snapshot and the lookup types of frametree.core.
#include <pybind11/pybind11.h>

#include "core_bindings.h"

namespace frametree::python {

void BindTree(pybind11::module_& /*m*/) {}

}  // namespace frametree::python
