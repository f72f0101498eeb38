// The parts of frametree.core, each bound in its own file.
#ifndef FRAMETREE_PYTHON_CORE_BINDINGS_H_
#define FRAMETREE_PYTHON_CORE_BINDINGS_H_

#include <pybind11/pybind11.h>

namespace frametree::python {

// DualQuaternion, RigidTransform (core/math).
void BindMath(pybind11::module_& m);
// FrameTree, Snapshot, the lookup types (core/tree).
void BindTree(pybind11::module_& m);

}  // namespace frametree::python

#endif  // FRAMETREE_PYTHON_CORE_BINDINGS_H_
