// frametree._mirror: the C++ Mirror (client/mirror.h) for frametree.Mirror (frametree/mirror.py).
// Reads answer with frametree.results types made here; errors are the exceptions of
// frametree.errors.from_status with the code, message and ErrorDetail of the engine's status.
// Lookups run with the GIL held (they take about as long as releasing and taking it back);
// the blocking waits release it.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstring>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "client/channel.h"
#include "client/client.h"
#include "client/mirror.h"
#include "py_arrays.h"
#include "py_results.h"
#include "py_status.h"
#include "py_tree_args.h"
#include "wire/error_detail.h"

namespace frametree::python {
namespace {

// The serialized ErrorDetail the server would send for `status` (code and message filled in,
// as wire::DetailOf does for the server's replies), or none when it carries none (a
// connection's error), as the Client reads it.
std::optional<std::string> DetailBytes(const absl::Status& status) {
  if (!GetErrorDetail(status)) return std::nullopt;
  return wire::DetailOf(status).SerializeAsString();
}

// A status of the engine raised as frametree.errors does for the Client.
[[noreturn]] void Raise(const absl::Status& status) { RaiseStatus(status, DetailBytes(status)); }

// The same, as an exception object (a LookupBatch entry holds it, not raised).
py::object ErrorObject(const absl::Status& status) {
  const std::optional<std::string> detail = DetailBytes(status);
  py::object from_status = py::module_::import("frametree.errors").attr("from_status");
  py::object payload = detail ? py::object(py::bytes(*detail)) : py::object(py::none());
  return from_status(static_cast<int>(status.code()), std::string(status.message()), payload);
}

absl::Duration Seconds(double s, const char* name) {
  if (!(s >= 0) || std::isinf(s)) {
    throw py::value_error(std::string(name) + " must be a finite number of seconds >= 0");
  }
  return absl::Seconds(s);
}

double SecondsOf(absl::Duration d) {
  return d == absl::InfiniteDuration() ? INFINITY : absl::ToDoubleSeconds(d);
}

// A lookup from the wrapper's arguments (Client.lookup's, without timeout).
struct QueryArgs {
  LookupQuery query;
  std::optional<TimeNs> source_time_ns;  // asked (time travel), as the Client reports it
};

QueryArgs ToQuery(const std::string& target, const std::string& source, py::handle time,
                  const std::string& interpolation, bool include_path, py::handle fixed_frame,
                  py::handle source_time, const char* time_name) {
  QueryArgs a;
  a.query.target = target;
  a.query.source = source;
  a.query.time = ToLookupTime(time, time_name);
  a.query.interpolation = ParseInterpolation(interpolation);
  a.query.include_path = include_path;
  if (!fixed_frame.is_none() || !source_time.is_none()) {
    if (fixed_frame.is_none() || source_time.is_none()) {
      throw py::value_error("time travel needs both fixed_frame and source_time");
    }
    a.query.fixed_frame = fixed_frame.cast<std::string>();
    a.source_time_ns = ToTimeNs(source_time, "source_time");
    a.query.source_time_ns = *a.source_time_ns;
  }
  return a;
}

// A query given as a tuple (target, source, time, interpolation, include_path, fixed_frame,
// source_time) by mirror.py.
QueryArgs ToQueryTuple(py::handle t, const std::string& what) {
  py::tuple q = py::reinterpret_borrow<py::tuple>(t);
  const std::string time_name = what + ".time";
  return ToQuery(q[0].cast<std::string>(), q[1].cast<std::string>(), q[2], q[3].cast<std::string>(),
                 q[4].cast<bool>(), q[5], q[6], time_name.c_str());
}

// A compose term from mirror.py: (RigidTransform-or-Transform | query tuple, invert).
ComposeTerm ToTerm(py::handle t, const std::string& what) {
  py::tuple pair = py::reinterpret_borrow<py::tuple>(t);
  ComposeTerm term;
  term.invert = pair[1].cast<bool>();
  if (py::isinstance<py::tuple>(pair[0])) {
    term.term = ToQueryTuple(pair[0], what).query;
  } else {
    term.term = ToRigidTransform(pair[0], what.c_str());
  }
  return term;
}

std::vector<Vector3> ToVectors(const Points& p) {
  std::vector<Vector3> out;
  out.reserve(p.count);
  const double* d = p.array.data();
  for (std::size_t i = 0; i < p.count; ++i) out.emplace_back(d[3 * i], d[3 * i + 1], d[3 * i + 2]);
  return out;
}

py::array_t<double> FromVectors(const std::vector<Vector3>& v, bool single) {
  py::array_t<double> a =
      single ? py::array_t<double>(3)
             : py::array_t<double>({static_cast<py::ssize_t>(v.size()), py::ssize_t{3}});
  double* d = a.mutable_data();
  for (std::size_t i = 0; i < v.size(); ++i) {
    d[3 * i] = v[i].x;
    d[3 * i + 1] = v[i].y;
    d[3 * i + 2] = v[i].z;
  }
  return a;
}

class PyMirror {
 public:
  PyMirror(const std::string& address, py::handle tls, const std::string& token, double timeout_s,
           const std::string& root, int32_t retained_revisions, py::handle max_history,
           py::handle staleness_bound_s, double keepalive_s, double initial_backoff_s,
           double max_backoff_s) {
    if (address.empty()) throw py::value_error("Mirror: empty server address");
    if (retained_revisions < 1) throw py::value_error("retained_revisions must be >= 1");
    ClientOptions client_options;
    client_options.token = token;
    client_options.default_timeout = Seconds(timeout_s, "timeout");
    if (!tls.is_none()) {
      // (ca, cert, key, server_name), "" for what is not given.
      py::tuple t = py::reinterpret_borrow<py::tuple>(tls);
      absl::StatusOr<client::TlsOptions> loaded = client::LoadTls(
          t[0].cast<std::string>(), t[1].cast<std::string>(), t[2].cast<std::string>());
      if (!loaded.ok()) Raise(loaded.status());
      loaded->enabled = true;
      loaded->server_name = t[3].cast<std::string>();
      client_options.channel.tls = *std::move(loaded);
    }
    MirrorOptions options;
    options.root = root;
    options.retained_revisions = retained_revisions;
    if (!max_history.is_none()) {
      py::tuple h = py::reinterpret_borrow<py::tuple>(max_history);
      options.max_history = HistoryLimits{h[0].cast<TimeNs>(), h[1].cast<int32_t>()};
    }
    if (!staleness_bound_s.is_none()) {
      options.staleness_bound = Seconds(staleness_bound_s.cast<double>(), "staleness_bound");
    }
    options.keepalive = Seconds(keepalive_s, "keepalive");
    options.initial_backoff = Seconds(initial_backoff_s, "initial_backoff");
    options.max_backoff = Seconds(max_backoff_s, "max_backoff");
    std::shared_ptr<grpc::Channel> channel = client::MakeChannel(address, client_options.channel);
    py::gil_scoped_release release;
    mirror_ = Mirror::Start(std::move(channel), std::move(options), client_options);
  }

  ~PyMirror() { Close(); }

  // Taken out under the GIL, so that no other thread reads a Mirror being destroyed; a wait
  // in progress holds its own reference, and the last one joins the follower thread.
  void Close() {
    std::shared_ptr<Mirror> m = std::move(mirror_);
    mirror_.reset();
    if (!m) return;
    py::gil_scoped_release release;
    m.reset();
  }

  // Reads run with the GIL held: Close() cannot run meanwhile.
  const Mirror& Get() const {
    if (!mirror_) throw py::value_error("Mirror is closed");
    return *mirror_;
  }
  // For a call that releases the GIL.
  std::shared_ptr<const Mirror> Hold() const {
    if (!mirror_) throw py::value_error("Mirror is closed");
    return mirror_;
  }

  void WaitUntilSynced(double timeout_s) const {
    const std::shared_ptr<const Mirror> m = Hold();
    const absl::Time deadline = absl::Now() + Seconds(timeout_s, "timeout");
    absl::Status s;
    {
      py::gil_scoped_release release;
      s = m->WaitUntilSynced(deadline);
    }
    if (!s.ok()) Raise(s);
  }

  void WaitForRevision(int64_t revision, double timeout_s) const {
    const std::shared_ptr<const Mirror> m = Hold();
    const absl::Time deadline = absl::Now() + Seconds(timeout_s, "timeout");
    absl::Status s;
    {
      py::gil_scoped_release release;
      s = m->WaitForRevision(revision, deadline);
    }
    if (!s.ok()) Raise(s);
  }

  py::object Lookup(const std::string& target, const std::string& source, py::handle time,
                    const std::string& interpolation, bool include_path, int64_t at_revision,
                    py::handle fixed_frame, py::handle source_time) const {
    const QueryArgs a = ToQuery(target, source, time, interpolation, include_path, fixed_frame,
                                source_time, "time");
    absl::StatusOr<LookupResult> r = Get().Lookup(a.query, at_revision);
    if (!r.ok()) Raise(r.status());
    return MakeLookupResult(*r, a.source_time_ns);
  }

  // The same lookup with the GIL released around the engine's call, for the measurement of
  // which is faster (bench/python/mirror_bench.py; BENCHMARKS.md).
  py::object LookupNoGil(const std::string& target, const std::string& source, py::handle time,
                         const std::string& interpolation, bool include_path, int64_t at_revision,
                         py::handle fixed_frame, py::handle source_time) const {
    const QueryArgs a = ToQuery(target, source, time, interpolation, include_path, fixed_frame,
                                source_time, "time");
    const std::shared_ptr<const Mirror> m = Hold();
    absl::StatusOr<LookupResult> r;
    {
      py::gil_scoped_release release;
      r = m->Lookup(a.query, at_revision);
    }
    if (!r.ok()) Raise(r.status());
    return MakeLookupResult(*r, a.source_time_ns);
  }

  py::object LookupBatch(py::sequence queries, int64_t at_revision) const {
    std::vector<LookupQuery> qs;
    std::vector<std::optional<TimeNs>> sources;
    for (std::size_t i = 0; i < py::len(queries); ++i) {
      QueryArgs a = ToQueryTuple(queries[i], "queries[" + std::to_string(i) + "]");
      qs.push_back(std::move(a.query));
      sources.push_back(a.source_time_ns);
    }
    absl::StatusOr<LookupBatchResult> r = Get().LookupBatch(qs, at_revision);
    if (!r.ok()) Raise(r.status());
    py::list results;
    for (std::size_t i = 0; i < r->results.size(); ++i) {
      const absl::StatusOr<LookupResult>& one = r->results[i];
      results.append(one.ok() ? MakeLookupResult(*one, sources[i]) : ErrorObject(one.status()));
    }
    return Types().lookup_batch_result(py::arg("revision") = r->revision,
                                       py::arg("results") = results);
  }

  py::object Compose(py::sequence terms, int64_t at_revision) const {
    std::vector<ComposeTerm> ts;
    for (std::size_t i = 0; i < py::len(terms); ++i) {
      ts.push_back(ToTerm(terms[i], "terms[" + std::to_string(i) + "]"));
    }
    absl::StatusOr<TransformResult> r = Get().Compose(ts, at_revision);
    if (!r.ok()) Raise(r.status());
    return Types().transform_result(py::arg("transform") = MakeTransform(r->X),
                                    py::arg("revision") = r->revision);
  }

  py::object Apply(py::handle term, py::handle points, py::handle vectors, py::sequence poses,
                   int64_t at_revision) const {
    const ComposeTerm X_AB = ToTerm(term, "transform_or_query");
    std::optional<Points> p, v;
    if (!points.is_none()) p = ReadPoints(points, "points");
    if (!vectors.is_none()) v = ReadPoints(vectors, "vectors");
    const std::vector<Vector3> points_B = p ? ToVectors(*p) : std::vector<Vector3>{};
    const std::vector<Vector3> vectors_B = v ? ToVectors(*v) : std::vector<Vector3>{};
    std::vector<RigidTransform> poses_B;
    for (std::size_t i = 0; i < py::len(poses); ++i) {
      poses_B.push_back(ToRigidTransform(poses[i], "poses"));
    }
    const std::shared_ptr<const Mirror> m = Hold();
    absl::StatusOr<ApplyResult> r;
    {
      // Large point clouds take milliseconds: other threads may run meanwhile.
      py::gil_scoped_release release;
      r = m->Apply(X_AB, points_B, vectors_B, poses_B, at_revision);
    }
    if (!r.ok()) Raise(r.status());
    py::list poses_A;
    for (const RigidTransform& X : r->poses_A) poses_A.append(MakeTransform(X));
    return Types().apply_result(py::arg("transform") = MakeTransform(r->X_AB),
                                py::arg("points") = FromVectors(r->points_A, p && p->single),
                                py::arg("vectors") = FromVectors(r->vectors_A, v && v->single),
                                py::arg("poses") = poses_A, py::arg("revision") = r->revision);
  }

  py::object ListFrames(const std::string& root, int64_t at_revision) const {
    absl::StatusOr<FrameList> r = Get().ListFrames(root, at_revision);
    if (!r.ok()) Raise(r.status());
    py::list frames;
    for (const FrameInfo& f : r->frames) frames.append(MakeFrameInfo(f));
    return Types().frame_list(py::arg("revision") = r->revision, py::arg("frames") = frames);
  }

  py::object GetFrame(const std::string& name, int64_t at_revision) const {
    absl::StatusOr<FrameAt> r = Get().GetFrame(name, at_revision);
    if (!r.ok()) Raise(r.status());
    return Types().frame_at(py::arg("revision") = r->revision,
                            py::arg("frame") = MakeFrameInfo(r->frame));
  }

  int64_t Revision() const { return Get().revision(); }

  py::dict Status() const {
    const MirrorStatus s = Get().status();
    py::dict d;
    d["state"] = MirrorStateName(s.state);
    d["revision"] = s.revision;
    d["server_revision"] = s.server_revision;
    d["behind"] = s.behind;
    d["behind_for"] = SecondsOf(s.behind_for);
    d["age"] = SecondsOf(s.age);
    d["commit_time_ns"] = s.commit_time_ns;
    d["frames"] = s.frames;
    d["approximate_bytes"] = s.approximate_bytes;
    d["resyncs"] = s.resyncs;
    d["reconnects"] = s.reconnects;
    d["incarnation"] = s.incarnation;
    d["last_error"] = s.last_error.ok() ? py::object(py::none()) : ErrorObject(s.last_error);
    d["first_sync"] = SecondsOf(s.first_sync);
    d["largest_message_bytes"] = s.largest_message_bytes;
    return d;
  }

  // The copy itself, for frametree.core: a core.Snapshot.
  py::object Snapshot(int64_t at_revision) const {
    absl::StatusOr<std::shared_ptr<const frametree::Snapshot>> s = Get().snapshot(at_revision);
    if (!s.ok()) Raise(s.status());
    return py::module_::import("frametree.core")
        .attr("_snapshot_from_capsule")(
            py::capsule(new std::shared_ptr<const frametree::Snapshot>(*std::move(s)),
                        "frametree.Snapshot", [](PyObject* c) {
                          delete static_cast<std::shared_ptr<const frametree::Snapshot>*>(
                              PyCapsule_GetPointer(c, "frametree.Snapshot"));
                        }));
  }

 private:
  std::shared_ptr<Mirror> mirror_;
};

}  // namespace
}  // namespace frametree::python

PYBIND11_MODULE(_mirror, m) {
  namespace py = pybind11;
  using frametree::python::PyMirror;
  using frametree::python::ResultTypes;
  m.doc() = "The C++ Mirror (client/mirror.h) under frametree.Mirror.";
  py::module_::import("frametree.core");  // RigidTransform's Python type
  m.def(
      "set_result_types",
      [](py::object transform, py::object lookup_result, py::object frame_info,
         py::object frame_list, py::object frame_at, py::object transform_result,
         py::object apply_result, py::object lookup_batch_result) {
        frametree::python::SetResultTypes(ResultTypes{transform, lookup_result, frame_info,
                                                      frame_list, frame_at, transform_result,
                                                      apply_result, lookup_batch_result});
      },
      py::arg("transform"), py::arg("lookup_result"), py::arg("frame_info"), py::arg("frame_list"),
      py::arg("frame_at"), py::arg("transform_result"), py::arg("apply_result"),
      py::arg("lookup_batch_result"));
  py::class_<PyMirror>(m, "MirrorCore")
      .def(py::init<const std::string&, py::handle, const std::string&, double, const std::string&,
                    int32_t, py::handle, py::handle, double, double, double>(),
           py::arg("address"), py::arg("tls"), py::arg("token"), py::arg("timeout"),
           py::arg("root"), py::arg("retained_revisions"), py::arg("max_history"),
           py::arg("staleness_bound"), py::arg("keepalive"), py::arg("initial_backoff"),
           py::arg("max_backoff"))
      .def("close", &PyMirror::Close)
      .def("wait_until_synced", &PyMirror::WaitUntilSynced, py::arg("timeout"))
      .def("wait_for_revision", &PyMirror::WaitForRevision, py::arg("revision"), py::arg("timeout"))
      .def("lookup", &PyMirror::Lookup)
      .def("lookup_nogil", &PyMirror::LookupNoGil)
      .def("lookup_batch", &PyMirror::LookupBatch)
      .def("compose", &PyMirror::Compose)
      .def("apply", &PyMirror::Apply)
      .def("list_frames", &PyMirror::ListFrames)
      .def("get_frame", &PyMirror::GetFrame)
      .def_property_readonly("revision", &PyMirror::Revision)
      .def("status", &PyMirror::Status)
      .def("snapshot", &PyMirror::Snapshot);
}
