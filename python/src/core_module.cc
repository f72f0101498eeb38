// frametree.core: the C++ core (core/math, core/tree) for Python, numpy in and out.
#include <pybind11/pybind11.h>

#include "core_bindings.h"

PYBIND11_MODULE(core, m) {
  m.doc() =
      "frametree's C++ core: dual quaternions, rigid transforms (X_AB maps coordinates in B to "
      "A; X_AC = X_AB * X_BC) and the frame tree. Quaternions are Hamilton, (w, x, y, z) unless "
      "an order is named.";
  frametree::python::BindMath(m);
  frametree::python::BindTree(m);
}
