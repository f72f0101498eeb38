// DualQuaternion and RigidTransform of frametree.core. Every formula is the core's
// (core/math); this file converts arguments and results only.
#include <pybind11/numpy.h>
#include <pybind11/operators.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstring>
#include <string>
#include <tuple>

#include "absl/strings/str_format.h"
#include "absl/types/span.h"
#include "core_bindings.h"
#include "frametree/core/dual_quaternion.h"
#include "frametree/core/packed_points.h"
#include "frametree/core/quaternion.h"
#include "frametree/core/rigid_transform.h"
#include "py_arrays.h"
#include "py_status.h"

namespace frametree::python {
namespace {

// Points and vectors above this count are transformed with the GIL released.
constexpr std::size_t kReleaseGilAbove = 4096;

py::array_t<double> DualQuaternionArray(const DualQuaternion& q) {
  const Quaternion& r = q.real();
  const Quaternion& d = q.dual();
  return MakeArray({r.w(), r.x(), r.y(), r.z(), d.w(), d.x(), d.y(), d.z()});
}

// out = X_AB applied to `in` (points: rotate and translate; vectors: rotate) in one C++ loop.
py::array_t<double> ApplyPacked(const RigidTransform& X_AB, py::handle in_obj, const char* name,
                                bool points) {
  const Points in = ReadPoints(in_obj, name);
  py::array_t<double> out = MakePointsLike(in);
  const absl::Span<const double> src(in.array.data(), 3 * in.count);
  const absl::Span<double> dst(out.mutable_data(), 3 * in.count);
  auto run = [&] {
    if (points) {
      TransformPackedPoints(X_AB, src, dst);
    } else {
      RotatePackedVectors(X_AB, src, dst);
    }
  };
  if (in.count > kReleaseGilAbove) {
    py::gil_scoped_release release;
    run();
  } else {
    run();
  }
  return out;
}

std::string Repr(const RigidTransform& X) {
  const Quaternion q = X.rotation();
  const Vector3 t = X.translation();
  return absl::StrFormat(
      "RigidTransform(rotation_wxyz=[%.17g, %.17g, %.17g, %.17g], translation=[%.17g, %.17g, "
      "%.17g])",
      q.w(), q.x(), q.y(), q.z(), t.x, t.y, t.z);
}

// The same 8 components as doubles compare (0.0 == -0.0; no tolerance, no double cover).
bool ExactlyEqual(const RigidTransform& a, const RigidTransform& b) {
  const auto parts = [](const RigidTransform& X) {
    const Quaternion& r = X.dual_quaternion().real();
    const Quaternion& d = X.dual_quaternion().dual();
    return std::array<double, 8>{r.w(), r.x(), r.y(), r.z(), d.w(), d.x(), d.y(), d.z()};
  };
  return parts(a) == parts(b);
}

DualQuaternion DualQuaternionFrom(py::handle real_wxyz, py::handle dual_wxyz) {
  return DualQuaternion(ReadQuaternion(real_wxyz, "real_wxyz"),
                        ReadQuaternion(dual_wxyz, "dual_wxyz"));
}

void BindDualQuaternion(py::module_& m) {
  py::class_<DualQuaternion>(m, "DualQuaternion",
                             "A dual quaternion r + εd (general algebra, not necessarily unit).")
      .def(py::init([](py::handle real_wxyz, py::handle dual_wxyz) {
             return DualQuaternionFrom(real_wxyz, dual_wxyz);
           }),
           py::arg("real_wxyz") = std::array<double, 4>{1, 0, 0, 0},
           py::arg("dual_wxyz") = std::array<double, 4>{0, 0, 0, 0})
      .def_static("identity", &DualQuaternion::Identity)
      .def_property_readonly(
          "real_wxyz", [](const DualQuaternion& q) { return MakeQuaternion(q.real()); },
          "The real part r, (w, x, y, z).")
      .def_property_readonly(
          "dual_wxyz", [](const DualQuaternion& q) { return MakeQuaternion(q.dual()); },
          "The dual part d, (w, x, y, z).")
      .def("as_array", &DualQuaternionArray, "(8,): real w, x, y, z, then dual w, x, y, z.")
      .def(py::self * py::self)
      .def(py::self + py::self)
      .def(py::self - py::self)
      .def(-py::self)
      .def(py::self * double())
      .def(double() * py::self)
      .def("quaternion_conjugate", &DualQuaternion::QuaternionConjugate, "Q† = r† + εd†.")
      .def("dual_conjugate", &DualQuaternion::DualConjugate, "Q_ε = r − εd.")
      .def("combined_conjugate", &DualQuaternion::CombinedConjugate, "Q_ε† = r† − εd†.")
      .def(
          "squared_norm",
          [](const DualQuaternion& q) {
            const DualNumber n = q.SquaredNorm();
            return std::make_tuple(n.real(), n.dual());
          },
          "Q Q† = |r|² + ε 2(r·d), as (real, dual).")
      .def(
          "norm",
          [](const DualQuaternion& q) {
            const DualNumber n = ValueOrValueError(q.Norm());
            return std::make_tuple(n.real(), n.dual());
          },
          "‖Q‖ = |r| + ε (r·d)/|r|, as (real, dual). ValueError if r = 0.")
      .def(
          "inverse", [](const DualQuaternion& q) { return ValueOrValueError(q.Inverse()); },
          "Q⁻¹ (Q Q⁻¹ = 1). ValueError if |r| = 0.")
      .def("is_finite", &DualQuaternion::IsFinite)
      .def("__repr__", [](const DualQuaternion& q) {
        const Quaternion& r = q.real();
        const Quaternion& d = q.dual();
        return absl::StrFormat(
            "DualQuaternion(real_wxyz=[%.17g, %.17g, %.17g, %.17g], dual_wxyz=[%.17g, %.17g, "
            "%.17g, %.17g])",
            r.w(), r.x(), r.y(), r.z(), d.w(), d.x(), d.y(), d.z());
      });
}

void BindRigidTransform(py::module_& m) {
  py::class_<RigidTransform>(
      m, "RigidTransform",
      "A rigid transform X_AB (p_A = X_AB * p_B), held as a unit dual quaternion r + ε½tr.\n"
      "Composition X_AC = X_AB * X_BC. Q and −Q are the same transform.")
      .def(py::init([] { return RigidTransform::Identity(); }), "The identity.")
      .def_static("identity", &RigidTransform::Identity)
      .def_static(
          "from_rotation_translation",
          [](py::handle q_wxyz, py::handle t) {
            return ValueOrValueError(RigidTransform::FromRotationTranslationChecked(
                ReadQuaternion(q_wxyz, "q_wxyz"), ReadVector3(t, "t")));
          },
          py::arg("q_wxyz"), py::arg("t") = std::array<double, 3>{0, 0, 0},
          "p ↦ R(q) p + t. q (w, x, y, z) must be unit within 1e-3; it is normalised.")
      .def_static(
          "from_quaternion",
          [](py::handle q, py::handle t, const std::string& order) {
            return ValueOrValueError(RigidTransform::FromRotationTranslationChecked(
                ReadQuaternion(q, "q", order), ReadVector3(t, "translation")));
          },
          py::arg("q"), py::arg("translation") = std::array<double, 3>{0, 0, 0}, py::kw_only(),
          py::arg("order") = "wxyz",
          "As from_rotation_translation, the quaternion in `order` (\"wxyz\" or \"xyzw\").")
      .def_static(
          "from_rpy",
          [](double roll, double pitch, double yaw, py::handle t) {
            const Vector3 translation = ReadVector3(t, "translation");
            if (!std::isfinite(roll) || !std::isfinite(pitch) || !std::isfinite(yaw)) {
              throw py::value_error("roll, pitch and yaw must be finite");
            }
            return ValueOrValueError(RigidTransform::FromRotationTranslationChecked(
                Quaternion::FromRollPitchYaw(roll, pitch, yaw), translation));
          },
          py::arg("roll"), py::arg("pitch"), py::arg("yaw"),
          py::arg("translation") = std::array<double, 3>{0, 0, 0},
          "Z-Y-X angles (radians) as ROS's setRPY: q = qz(yaw) qy(pitch) qx(roll).")
      .def_static(
          "from_matrix",
          [](py::handle m4) {
            return ValueOrValueError(RigidTransform::FromMatrix4(ReadMatrix4(m4, "matrix")));
          },
          py::arg("matrix"),
          "From a (4, 4) or (3, 4) [R | t]. ValueError unless R is a rotation (1e-6).")
      .def_static(
          "from_dual_quaternion",
          [](py::handle real_wxyz, py::handle dual_wxyz) {
            return ValueOrValueError(
                RigidTransform::FromDualQuaternion(DualQuaternionFrom(real_wxyz, dual_wxyz)));
          },
          py::arg("real_wxyz"), py::arg("dual_wxyz"),
          "From raw components; ValueError unless |r| = 1 within 1e-3 and r·d = 0 within "
          "1e-6(1 + |d|); re-normalised.")
      .def_static(
          "from_stored_dual_quaternion",
          [](py::handle real_wxyz, py::handle dual_wxyz) {
            return ValueOrValueError(
                RigidTransform::FromStoredDualQuaternion(DualQuaternionFrom(real_wxyz, dual_wxyz)));
          },
          py::arg("real_wxyz"), py::arg("dual_wxyz"),
          "The same checks as from_dual_quaternion; the components are kept bit for bit.")
      .def_static(
          "exp",
          [](py::handle angular, py::handle linear) {
            return RigidTransform::Exp(
                Twist{ReadVector3(angular, "angular"), ReadVector3(linear, "linear")});
          },
          py::arg("angular"), py::arg("linear"), "exp of the twist (ω, v).")
      .def_static("sclerp", &RigidTransform::ScLerp, py::arg("a"), py::arg("b"), py::arg("tau"),
                  "Screw linear interpolation: a at τ = 0, b at τ = 1.")
      .def_static("slerp_lerp", &RigidTransform::SlerpLerp, py::arg("a"), py::arg("b"),
                  py::arg("tau"), "tf2's: slerp of the rotations, lerp of the translations.")
      .def_property_readonly(
          "rotation_wxyz", [](const RigidTransform& X) { return MakeQuaternion(X.rotation()); },
          "The unit rotation quaternion, ndarray (4,): w, x, y, z (sign as stored).")
      .def_property_readonly(
          "translation", [](const RigidTransform& X) { return MakeVector3(X.translation()); },
          "t = 2 d r†, ndarray (3,).")
      .def(
          "quaternion",
          [](const RigidTransform& X, const std::string& order) {
            return MakeQuaternion(X.rotation(), order);
          },
          py::arg("order") = "wxyz", "The rotation quaternion in `order` (\"wxyz\" or \"xyzw\").")
      .def(
          "rpy",
          [](const RigidTransform& X) {
            const RollPitchYaw a = X.rotation().ToRollPitchYaw();
            return std::make_tuple(a.roll, a.pitch, a.yaw);
          },
          "(roll, pitch, yaw) radians, Z-Y-X, pitch in [−π/2, π/2].")
      .def(
          "matrix", [](const RigidTransform& X) { return MakeMatrix4(X.ToMatrix4()); },
          "The homogeneous (4, 4) matrix.")
      .def(
          "dual_quaternion",
          [](const RigidTransform& X) { return DualQuaternionArray(X.dual_quaternion()); },
          "(8,): real w, x, y, z, then dual w, x, y, z.")
      .def(
          "as_dual_quaternion", [](const RigidTransform& X) { return X.dual_quaternion(); },
          "The dual quaternion, as a DualQuaternion.")
      .def("inverse", &RigidTransform::Inverse, "X_BA = X_AB⁻¹.")
      .def(py::self * py::self, "X_AC = X_AB * X_BC.")
      .def(
          "apply_points",
          [](const RigidTransform& X, py::handle points) {
            return ApplyPacked(X, points, "points", true);
          },
          py::arg("points"), "p_A = X_AB p_B for ndarray (N, 3) or (3,); float64 out.")
      .def(
          "apply_vectors",
          [](const RigidTransform& X, py::handle vectors) {
            return ApplyPacked(X, vectors, "vectors", false);
          },
          py::arg("vectors"), "v_A = R_AB v_B (no translation) for ndarray (N, 3) or (3,).")
      .def(
          "log",
          [](const RigidTransform& X) {
            const Twist tw = X.Log();
            return std::make_tuple(MakeVector3(tw.angular), MakeVector3(tw.linear));
          },
          "The principal log as a twist (angular ω, linear v).")
      .def("power", &RigidTransform::Power, py::arg("tau"), "X^τ = exp(τ log X).")
      .def("normalized", &RigidTransform::Normalized)
      .def("canonicalized", &RigidTransform::Canonicalized, "The sign with w ≥ 0.")
      .def("is_approx", &RigidTransform::IsApprox, py::arg("other"), py::arg("rot_tol_rad"),
           py::arg("trans_tol_m"), "Within both tolerances, whatever the signs.")
      .def("rotation_angle_to", &RigidTransform::RotationAngleTo, py::arg("other"))
      .def("translation_distance_to", &RigidTransform::TranslationDistanceTo, py::arg("other"))
      .def("exactly_equal", &ExactlyEqual, py::arg("other"),
           "The same 8 components, as doubles compare (no tolerance).")
      .def("__repr__", &Repr)
      .def(py::pickle(
          [](const RigidTransform& X) { return DualQuaternionArray(X.dual_quaternion()); },
          [](const py::array_t<double>& state) {
            const auto a = ReadFixed<8>(state, "state");
            return ValueOrValueError(RigidTransform::FromStoredDualQuaternion(DualQuaternion(
                Quaternion(a[0], a[1], a[2], a[3]), Quaternion(a[4], a[5], a[6], a[7]))));
          }));
}

}  // namespace

void BindMath(py::module_& m) {
  BindDualQuaternion(m);
  BindRigidTransform(m);
}

}  // namespace frametree::python
