#include "py_tree_args.h"

#include <string>

#include "py_status.h"

namespace frametree::python {

RigidTransform ToRigidTransform(py::handle obj, const char* name) {
  if (py::isinstance<RigidTransform>(obj)) return obj.cast<const RigidTransform&>();
  if (py::hasattr(obj, "core")) {
    py::object inner = obj.attr("core");
    if (py::isinstance<RigidTransform>(inner)) return inner.cast<const RigidTransform&>();
  }
  throw py::type_error(std::string(name) + " must be a frametree.Transform or a " +
                       "frametree.core.RigidTransform, got " +
                       std::string(py::str(py::type::handle_of(obj).attr("__name__"))));
}

const char* LookupTimeModeName(LookupTime::Mode mode) {
  switch (mode) {
    case LookupTime::Mode::kLatest:
      return "latest";
    case LookupTime::Mode::kLatestCommon:
      return "latest_common";
    case LookupTime::Mode::kAt:
      return "at";
  }
  return "latest";
}

TimeNs ToTimeNs(py::handle obj, const char* name) {
  if (PyLong_Check(obj.ptr()) && !PyBool_Check(obj.ptr())) {
    int overflow = 0;
    const long long v = PyLong_AsLongLongAndOverflow(obj.ptr(), &overflow);
    if (overflow != 0) {
      throw py::value_error(std::string(name) + ": does not fit int64 nanoseconds");
    }
    return static_cast<TimeNs>(v);
  }
  py::object to_ns;
  try {
    to_ns = py::module_::import("frametree.times").attr("to_ns");
  } catch (py::error_already_set& e) {
    if (!e.matches(PyExc_ImportError)) throw;
    if (PyIndex_Check(obj.ptr()) && !PyBool_Check(obj.ptr())) {
      return py::reinterpret_steal<py::object>(PyNumber_Index(obj.ptr())).cast<TimeNs>();
    }
    throw py::type_error(std::string(name) + " must be int nanoseconds since the epoch");
  }
  return to_ns(obj, name).cast<TimeNs>();
}

LookupTime ToLookupTime(py::handle obj, const char* name) {
  if (obj.is_none()) return LookupTime::Latest();
  if (PyUnicode_Check(obj.ptr())) {
    const std::string s = obj.cast<std::string>();
    if (s == "latest") return LookupTime::Latest();
    if (s == "latest_common") return LookupTime::LatestCommon();
    throw py::value_error(std::string(name) +
                          ": expected None, 'latest', 'latest_common' or a time, not '" + s + "'");
  }
  if (py::isinstance<LookupTime>(obj)) return obj.cast<LookupTime>();
  return LookupTime::At(ToTimeNs(obj, name));
}

Interpolation ParseInterpolation(const std::string& name) {
  if (name == "sclerp") return Interpolation::kScLerp;
  if (name == "slerp_lerp") return Interpolation::kSlerpLerp;
  throw py::value_error("interpolation: expected 'sclerp' or 'slerp_lerp', not '" + name + "'");
}

FrameOp ToFrameOp(py::handle op) {
  if (py::isinstance<PutFrame>(op)) return op.cast<PutFrame>();
  if (py::isinstance<MoveFrame>(op)) return op.cast<MoveFrame>();
  if (py::isinstance<DeleteFrame>(op)) return op.cast<DeleteFrame>();
  throw py::type_error("ops must be core.PutFrame, core.MoveFrame or core.DeleteFrame, got " +
                       std::string(py::str(py::type::handle_of(op).attr("__name__"))));
}

std::optional<std::string> SerializeDetail(const absl::Status& status, const WireDetail& d) {
  py::module_ pb;
  try {
    pb = py::module_::import("frametree.v1.frametree_pb2");
  } catch (py::error_already_set& e) {
    if (!e.matches(PyExc_ImportError)) throw;
    return std::nullopt;
  }
  py::object detail = pb.attr("ErrorDetail")();
  detail.attr("code") = static_cast<int>(status.code());
  detail.attr("message") = std::string(status.message());
  if (!d.frame.empty()) detail.attr("frame") = d.frame;
  if (!d.edge.empty()) detail.attr("edge") = d.edge;
  if (!d.field.empty()) detail.attr("field") = d.field;
  detail.attr("revision") = d.revision;
  const auto set_time = [&detail](const char* field, const std::optional<TimeNs>& ns) {
    if (!ns) return;
    // Floor seconds, 0 <= nanos < 1e9, as google.protobuf.Timestamp wants.
    TimeNs seconds = *ns / 1'000'000'000;
    TimeNs nanos = *ns % 1'000'000'000;
    if (nanos < 0) {
      nanos += 1'000'000'000;
      seconds -= 1;
    }
    py::object ts = detail.attr(field);
    ts.attr("seconds") = seconds;
    ts.attr("nanos") = nanos;
  };
  set_time("available_from", d.available_from);
  set_time("available_until", d.available_until);
  set_time("requested_time", d.requested_time);
  return detail.attr("SerializeToString")().cast<std::string>();
}

std::optional<std::string> RevisionDetail(const absl::Status& status, int64_t revision) {
  WireDetail d;
  d.revision = revision;
  return SerializeDetail(status, d);
}

void RaiseLookupError(const Snapshot& snapshot, const absl::Status& status,
                      const ErrorDetail& core_detail, const std::string& target,
                      const std::string& source, const std::string& fixed, bool at_time) {
  WireDetail d;
  d.revision = snapshot.revision();
  if (absl::IsNotFound(status)) {
    for (const auto& [name, field] :
         {std::pair{&target, "target_frame"}, std::pair{&source, "source_frame"},
          std::pair{&fixed, "fixed_frame"}}) {
      if (!name->empty() && !snapshot.Contains(*name)) {
        d.frame = *name;
        d.field = field;
        break;
      }
    }
  } else if (absl::IsFailedPrecondition(status)) {
    d.frame = source;  // different trees: the source cannot reach the target
    d.field = "source_frame";
  } else if (absl::IsOutOfRange(status)) {
    if (!core_detail.edges.empty()) {
      d.edge = core_detail.edges.front();
      d.frame = core_detail.edges.front();
      if (core_detail.available_from && core_detail.available_until) {
        d.available_from = core_detail.available_from;
        d.available_until = core_detail.available_until;
      }
    }
    d.requested_time = core_detail.time_ns;
    d.field = at_time ? "time" : "mode";  // the time asked, or the mode that chose one
  }
  RaiseStatus(status, SerializeDetail(status, d));
}

void RaiseFrameError(const Snapshot& snapshot, const absl::Status& status, const std::string& frame,
                     const char* field) {
  WireDetail d;
  d.revision = snapshot.revision();
  d.frame = frame;
  d.field = field;
  RaiseStatus(status, SerializeDetail(status, d));
}

void RaiseCommitError(const FrameTree& tree, const absl::Status& status,
                      const ErrorDetail& core_detail) {
  WireDetail d;
  d.revision = tree.revision();
  d.frame = core_detail.frame;
  if (core_detail.op) {
    d.field = "ops[" + std::to_string(*core_detail.op) + "]";
    if (core_detail.pose) d.field += ".poses[" + std::to_string(*core_detail.pose) + "]";
    switch (core_detail.field) {
      case ErrorDetail::Field::kName:
        d.field += ".name";
        break;
      case ErrorDetail::Field::kParent:
        d.field += ".parent";
        break;
      case ErrorDetail::Field::kPose:
        if (!core_detail.pose) d.field += ".pose";
        break;
      case ErrorDetail::Field::kNone:
        break;
    }
  } else if (status.code() == absl::StatusCode::kAborted) {
    d.field = "expected_revision";
  }
  RaiseStatus(status, SerializeDetail(status, d));
}

}  // namespace frametree::python
