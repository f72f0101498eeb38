#include "py_results.h"

#include <optional>
#include <string>
#include <utility>

namespace frametree::python {
namespace {

ResultTypes* types = nullptr;  // never freed: the classes live as long as the interpreter

// Interned attribute names.
PyObject* Name(const char* s) { return PyUnicode_InternFromString(s); }

struct Names {
  PyObject* rt = Name("_rt");
  PyObject* transform = Name("transform");
  PyObject* revision = Name("revision");
  PyObject* time_ns = Name("time_ns");
  PyObject* source_time_ns = Name("source_time_ns");
  PyObject* path = Name("path");
  PyObject* name = Name("name");
  PyObject* parent = Name("parent");
  PyObject* kind = Name("kind");
  PyObject* newest_stamp_ns = Name("newest_stamp_ns");
  PyObject* oldest_stamp_ns = Name("oldest_stamp_ns");
  PyObject* sample_count = Name("sample_count");
  PyObject* ttl_ns = Name("ttl_ns");
  PyObject* history_window_ns = Name("history_window_ns");
  PyObject* history_max_samples = Name("history_max_samples");
  PyObject* authority = Name("authority");
  PyObject* modified_revision = Name("modified_revision");
  PyObject* depth = Name("depth");
  PyObject* child_count = Name("child_count");
};

const Names& N() {
  static const Names* names = new Names();
  return *names;
}

py::object Optional(const std::optional<int64_t>& v) {
  return v ? py::object(py::int_(*v)) : py::object(py::none());
}

}  // namespace

void SetResultTypes(ResultTypes t) {
  if (types == nullptr) types = new ResultTypes();
  *types = std::move(t);
}

const ResultTypes& Types() {
  if (types == nullptr) throw py::value_error("frametree._mirror: result types not set");
  return *types;
}

py::object MakeSlots(const py::object& cls,
                     std::initializer_list<std::pair<PyObject*, PyObject*>> fields) {
  auto* type = reinterpret_cast<PyTypeObject*>(cls.ptr());
  py::object obj = py::reinterpret_steal<py::object>(type->tp_alloc(type, 0));
  if (!obj) throw py::error_already_set();
  for (const auto& [name, value] : fields) {
    // The generic path bypasses the frozen class's __setattr__ (as object.__setattr__ does).
    if (PyObject_GenericSetAttr(obj.ptr(), name, value) != 0) throw py::error_already_set();
  }
  return obj;
}

py::object MakeTransform(const RigidTransform& X) {
  py::object rt = py::cast(X);
  return MakeSlots(Types().transform, {{N().rt, rt.ptr()}});
}

py::object MakeLookupResult(const LookupResult& r, const std::optional<TimeNs>& source_time_ns) {
  const Names& n = N();
  py::object transform = MakeTransform(r.X_TS);
  py::int_ revision(r.revision);
  py::object time_ns = Optional(r.time_ns);
  py::object source = Optional(source_time_ns);
  py::tuple path(r.path.size());
  for (std::size_t i = 0; i < r.path.size(); ++i) path[i] = py::str(r.path[i]);
  return MakeSlots(Types().lookup_result, {{n.transform, transform.ptr()},
                                           {n.revision, revision.ptr()},
                                           {n.time_ns, time_ns.ptr()},
                                           {n.source_time_ns, source.ptr()},
                                           {n.path, path.ptr()}});
}

py::object MakeFrameInfo(const FrameInfo& f) {
  const Names& n = N();
  const bool dynamic = f.kind == FrameKind::kDynamic;
  py::str name(f.name), parent(f.parent), authority(f.authority);
  py::str kind(dynamic ? "dynamic" : "static");
  py::object transform = MakeTransform(f.X_PC);
  py::object newest = Optional(f.newest_stamp_ns);
  py::object oldest = Optional(f.oldest_stamp_ns);
  py::int_ count(f.sample_count);
  py::object ttl = Optional(f.ttl_ns);
  // As the Client reads a frame: the history limits of a dynamic frame only.
  py::object window =
      dynamic && f.history ? py::object(py::int_(f.history->window_ns)) : py::object(py::none());
  py::object max_samples = dynamic && f.history && f.history->max_samples > 0
                               ? py::object(py::int_(f.history->max_samples))
                               : py::object(py::none());
  py::int_ modified(f.modified_revision), depth(f.depth), children(f.child_count);
  return MakeSlots(Types().frame_info, {{n.name, name.ptr()},
                                        {n.parent, parent.ptr()},
                                        {n.kind, kind.ptr()},
                                        {n.transform, transform.ptr()},
                                        {n.newest_stamp_ns, newest.ptr()},
                                        {n.oldest_stamp_ns, oldest.ptr()},
                                        {n.sample_count, count.ptr()},
                                        {n.ttl_ns, ttl.ptr()},
                                        {n.history_window_ns, window.ptr()},
                                        {n.history_max_samples, max_samples.ptr()},
                                        {n.authority, authority.ptr()},
                                        {n.modified_revision, modified.ptr()},
                                        {n.depth, depth.ptr()},
                                        {n.child_count, children.ptr()}});
}

}  // namespace frametree::python
