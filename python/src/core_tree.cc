// FrameTree, Snapshot and the lookup types of frametree.core: the core's frame tree (the engine
// the server and the Mirror run) in process. Errors are the exceptions of frametree.errors (the
// code of the core's absl::Status, its message, and an ErrorDetail with the frame, edge, time
// range and revision the core reports).
#include <pybind11/functional.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <variant>
#include <vector>

#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "core_bindings.h"
#include "frametree/core/frame_tree.h"
#include "py_arrays.h"
#include "py_status.h"
#include "py_tree_args.h"

namespace frametree::python {
namespace {

// A snapshot held by Python (shared with the tree; it stays readable after the tree is gone).
struct PySnapshot {
  std::shared_ptr<const Snapshot> snapshot;
};

const char* KindName(FrameKind kind) { return kind == FrameKind::kDynamic ? "dynamic" : "static"; }

FrameKind ParseKind(const std::string& kind) {
  if (kind == "static") return FrameKind::kStatic;
  if (kind == "dynamic") return FrameKind::kDynamic;
  throw py::value_error("kind must be \"static\" or \"dynamic\", got \"" + kind + "\"");
}

const char* ChangeKindName(ChangeKind kind) {
  switch (kind) {
    case ChangeKind::kCreated:
      return "created";
    case ChangeKind::kUpdated:
      return "updated";
    case ChangeKind::kReparented:
      return "reparented";
    case ChangeKind::kRetyped:
      return "retyped";
    case ChangeKind::kDeleted:
      return "deleted";
    case ChangeKind::kExpired:
      return "expired";
  }
  return "unknown";
}

MoveFrame::Side ParseSide(const std::string& side) {
  if (side == "in_parent") return MoveFrame::Side::kInParent;
  if (side == "in_frame") return MoveFrame::Side::kInFrame;
  throw py::value_error("side must be \"in_parent\" or \"in_frame\", got \"" + side + "\"");
}

// A pose of a PutFrame: a RigidTransform (or anything with .core, a frametree.Transform), or a
// (stamp_ns, transform) pair, or a core.Sample.
PoseInput ToPoseInput(py::handle item) {
  if (py::isinstance<Sample>(item)) {
    const Sample& s = item.cast<const Sample&>();
    return PoseInput{s.stamp_ns, s.X_PC};
  }
  if (py::isinstance<py::tuple>(item) || py::isinstance<py::list>(item)) {
    py::sequence seq = py::reinterpret_borrow<py::sequence>(item);
    if (py::len(seq) != 2) {
      throw py::value_error("a pose must be a transform or a (stamp_ns, transform) pair");
    }
    std::optional<TimeNs> stamp;
    if (!seq[0].is_none()) stamp = seq[0].cast<TimeNs>();
    return PoseInput{stamp, ToRigidTransform(seq[1], "poses")};
  }
  return PoseInput{std::nullopt, ToRigidTransform(item, "poses")};
}

void BindTimeAndResults(py::module_& m) {
  py::class_<LookupTime>(m, "LookupTime",
                         "When a lookup evaluates the dynamic edges: latest, latest_common or at.")
      .def_static("latest", &LookupTime::Latest)
      .def_static("latest_common", &LookupTime::LatestCommon)
      .def_static("at", &LookupTime::At, py::arg("time_ns"))
      .def_property_readonly("mode", [](const LookupTime& t) { return LookupTimeModeName(t.mode); })
      .def_readonly("time_ns", &LookupTime::time_ns)
      .def("__repr__", [](const LookupTime& t) {
        if (t.mode == LookupTime::Mode::kAt)
          return "LookupTime.at(" + std::to_string(t.time_ns) + ")";
        return std::string("LookupTime.") + LookupTimeModeName(t.mode) + "()";
      });

  py::class_<LookupResult>(m, "LookupResult",
                           "X_TS (p_T = X_TS p_S) and when and where it was read.")
      .def_readonly("transform", &LookupResult::X_TS)
      .def_readonly("time_ns", &LookupResult::time_ns)
      .def_readonly("source_time_ns", &LookupResult::source_time_ns)
      .def_readonly("revision", &LookupResult::revision)
      .def_property_readonly("path",
                             [](const LookupResult& r) {
                               py::tuple t(r.path.size());
                               for (std::size_t i = 0; i < r.path.size(); ++i) t[i] = r.path[i];
                               return t;
                             })
      .def("__repr__", [](const LookupResult& r) {
        return "LookupResult(revision=" + std::to_string(r.revision) +
               ", time_ns=" + (r.time_ns ? std::to_string(*r.time_ns) : "None") + ")";
      });

  py::class_<Sample>(m, "Sample", "One stamped pose X_PC of a dynamic edge.")
      .def(py::init([](TimeNs stamp_ns, py::handle X) {
             return Sample{stamp_ns, ToRigidTransform(X, "transform")};
           }),
           py::arg("stamp_ns"), py::arg("transform"))
      .def_readonly("stamp_ns", &Sample::stamp_ns)
      .def_readonly("transform", &Sample::X_PC);

  py::class_<FrameRecord>(m, "FrameRecord", "The full state of one frame.")
      .def_readonly("name", &FrameRecord::name)
      .def_readonly("parent", &FrameRecord::parent)
      .def_property_readonly("kind", [](const FrameRecord& r) { return KindName(r.kind); })
      .def_readonly("samples", &FrameRecord::samples)
      .def_readonly("ttl_ns", &FrameRecord::ttl_ns)
      .def_property_readonly("history_window_ns",
                             [](const FrameRecord& r) { return r.history.window_ns; })
      .def_property_readonly("history_max_samples",
                             [](const FrameRecord& r) { return r.history.max_samples; })
      .def_readonly("authority", &FrameRecord::authority)
      .def_readonly("modified_revision", &FrameRecord::modified_revision)
      .def_readonly("last_arrival_ns", &FrameRecord::last_arrival_ns)
      .def_readonly("depth", &FrameRecord::depth)
      .def_readonly("child_count", &FrameRecord::child_count)
      .def("__repr__", [](const FrameRecord& r) {
        return "FrameRecord(name='" + r.name + "', parent='" + r.parent + "', kind='" +
               KindName(r.kind) + "')";
      });

  py::class_<FrameChange>(m, "FrameChange")
      .def_readonly("frame", &FrameChange::frame)
      .def_property_readonly("kind", [](const FrameChange& c) { return ChangeKindName(c.kind); })
      .def_readonly("parent", &FrameChange::parent)
      .def("__repr__", [](const FrameChange& c) {
        return "FrameChange(frame='" + c.frame + "', kind='" + ChangeKindName(c.kind) +
               "', parent='" + c.parent + "')";
      });

  py::class_<ChangeEvent, std::shared_ptr<ChangeEvent>>(m, "ChangeEvent", "One committed revision.")
      .def_readonly("revision", &ChangeEvent::revision)
      .def_readonly("commit_time_ns", &ChangeEvent::commit_time_ns)
      .def_property_readonly("source",
                             [](const ChangeEvent& e) {
                               return e.source == EventSource::kExpiry ? "expiry" : "batch";
                             })
      .def_readonly("authority", &ChangeEvent::authority)
      .def_readonly("changes", &ChangeEvent::changes)
      .def("__repr__", [](const ChangeEvent& e) {
        return "ChangeEvent(revision=" + std::to_string(e.revision) +
               ", changes=" + std::to_string(e.changes.size()) + ")";
      });
}

void BindOps(py::module_& m) {
  py::class_<PutFrame>(m, "PutFrame",
                       "Create or update frame `name` under `parent` (\"\" = a root). poses: "
                       "transforms, or (stamp_ns, transform) pairs (dynamic frames).")
      .def(py::init([](std::string name, std::string parent, const std::string& kind,
                       py::iterable poses, std::optional<TimeNs> ttl_ns,
                       std::optional<TimeNs> history_window_ns,
                       std::optional<int32_t> history_max_samples) {
             PutFrame put;
             put.name = std::move(name);
             put.parent = std::move(parent);
             put.kind = ParseKind(kind);
             for (py::handle item : poses) put.poses.push_back(ToPoseInput(item));
             put.ttl_ns = ttl_ns;
             if (history_window_ns || history_max_samples) {
               HistoryLimits limits;
               if (history_window_ns) limits.window_ns = *history_window_ns;
               if (history_max_samples) limits.max_samples = *history_max_samples;
               put.history = limits;
             }
             return put;
           }),
           py::arg("name"), py::arg("parent") = "", py::arg("kind") = "static",
           py::arg("poses") = py::tuple(), py::kw_only(), py::arg("ttl_ns") = py::none(),
           py::arg("history_window_ns") = py::none(), py::arg("history_max_samples") = py::none())
      .def_readonly("name", &PutFrame::name)
      .def_readonly("parent", &PutFrame::parent)
      .def_property_readonly("kind", [](const PutFrame& p) { return KindName(p.kind); })
      .def_property_readonly("poses",
                             [](const PutFrame& p) {
                               py::list out;
                               for (const PoseInput& in : p.poses) {
                                 out.append(py::make_tuple(in.stamp_ns, in.X_PC));
                               }
                               return out;
                             })
      .def_readonly("ttl_ns", &PutFrame::ttl_ns);

  py::class_<MoveFrame>(m, "MoveFrame",
                        "Move frame `name` by `delta` on its newest value: side \"in_parent\" "
                        "(X_PC ← Δ X_PC) or \"in_frame\" (X_PC ← X_PC Δ).")
      .def(py::init([](std::string name, py::handle delta, const std::string& side,
                       std::optional<TimeNs> stamp_ns) {
             return MoveFrame{std::move(name), ToRigidTransform(delta, "delta"), ParseSide(side),
                              stamp_ns};
           }),
           py::arg("name"), py::arg("delta"), py::arg("side") = "in_parent", py::kw_only(),
           py::arg("stamp_ns") = py::none())
      .def_readonly("name", &MoveFrame::name)
      .def_readonly("delta", &MoveFrame::delta)
      .def_property_readonly("side",
                             [](const MoveFrame& mv) {
                               return mv.side == MoveFrame::Side::kInFrame ? "in_frame"
                                                                           : "in_parent";
                             })
      .def_readonly("stamp_ns", &MoveFrame::stamp_ns);

  py::class_<DeleteFrame>(m, "DeleteFrame", "Delete a frame (with its subtree: recursive).")
      .def(py::init([](std::string name, bool recursive) {
             return DeleteFrame{std::move(name), recursive};
           }),
           py::arg("name"), py::arg("recursive") = false)
      .def_readonly("name", &DeleteFrame::name)
      .def_readonly("recursive", &DeleteFrame::recursive);
}

LookupResult SnapshotLookup(const Snapshot& s, const std::string& target, const std::string& source,
                            py::handle time, const std::string& interpolation, bool include_path) {
  const LookupTime t = ToLookupTime(time, "time");
  const LookupOptions options{ParseInterpolation(interpolation), include_path};
  ErrorDetail detail;
  absl::StatusOr<LookupResult> r = s.Lookup(target, source, t, options, &detail);
  if (!r.ok()) {
    RaiseLookupError(s, r.status(), detail, target, source, "", t.mode == LookupTime::Mode::kAt);
  }
  return *std::move(r);
}

void BindSnapshot(py::module_& m) {
  py::class_<PySnapshot>(m, "Snapshot", "One immutable revision of a FrameTree.")
      .def_property_readonly("revision", [](const PySnapshot& s) { return s.snapshot->revision(); })
      .def_property_readonly("commit_time_ns",
                             [](const PySnapshot& s) { return s.snapshot->commit_time_ns(); })
      .def_property_readonly("frame_count",
                             [](const PySnapshot& s) { return s.snapshot->frame_count(); })
      .def(
          "contains",
          [](const PySnapshot& s, const std::string& name) { return s.snapshot->Contains(name); },
          py::arg("name"))
      .def("__contains__",
           [](const PySnapshot& s, const std::string& name) { return s.snapshot->Contains(name); })
      .def("__len__", [](const PySnapshot& s) { return s.snapshot->frame_count(); })
      .def(
          "get_frame",
          [](const PySnapshot& s, const std::string& name, bool with_samples) {
            absl::StatusOr<FrameRecord> r = s.snapshot->GetFrame(name, with_samples);
            if (!r.ok()) RaiseFrameError(*s.snapshot, r.status(), name, "name");
            return *std::move(r);
          },
          py::arg("name"), py::arg("with_samples") = true)
      .def(
          "newest_sample",
          [](const PySnapshot& s, const std::string& name) {
            return s.snapshot->NewestSample(name);
          },
          py::arg("name"), "The newest sample (static: the pose at stamp 0), or None.")
      .def(
          "list_frames",
          [](const PySnapshot& s, const std::string& root, bool with_samples) {
            absl::StatusOr<std::vector<FrameRecord>> r = s.snapshot->ListFrames(root, with_samples);
            if (!r.ok()) RaiseFrameError(*s.snapshot, r.status(), root, "root");
            return *std::move(r);
          },
          py::arg("root") = "", py::arg("with_samples") = false,
          "Every frame sorted by name, or `root`'s subtree.")
      .def(
          "lookup",
          [](const PySnapshot& s, const std::string& target, const std::string& source,
             py::handle time, const std::string& interpolation, bool include_path) {
            return SnapshotLookup(*s.snapshot, target, source, time, interpolation, include_path);
          },
          py::arg("target"), py::arg("source"), py::arg("time") = py::none(), py::kw_only(),
          py::arg("interpolation") = "sclerp", py::arg("include_path") = false,
          "X_target_source. time: None or \"latest\", \"latest_common\", int ns, or a "
          "LookupTime. interpolation: \"sclerp\" or \"slerp_lerp\".")
      .def(
          "lookup_time_travel",
          [](const PySnapshot& s, const std::string& target, py::handle target_time,
             const std::string& source, py::handle source_time, const std::string& fixed,
             const std::string& interpolation, bool include_path) {
            const LookupOptions options{ParseInterpolation(interpolation), include_path};
            const LookupTime t1 = ToLookupTime(target_time, "target_time");
            ErrorDetail detail;
            absl::StatusOr<LookupResult> r = s.snapshot->LookupTimeTravel(
                target, t1, source, ToLookupTime(source_time, "source_time"), fixed, options,
                &detail);
            if (!r.ok()) {
              RaiseLookupError(*s.snapshot, r.status(), detail, target, source, fixed,
                               t1.mode == LookupTime::Mode::kAt);
            }
            return *std::move(r);
          },
          py::arg("target"), py::arg("target_time"), py::arg("source"), py::arg("source_time"),
          py::arg("fixed"), py::kw_only(), py::arg("interpolation") = "sclerp",
          py::arg("include_path") = false,
          "tf2's advanced lookup: X_T(t1)S(t2) = X_TF(t1) X_FS(t2) through the fixed frame F.")
      .def(
          "path_edges",
          [](const PySnapshot& s, const std::string& target, const std::string& source) {
            absl::StatusOr<std::vector<FrameId>> r = s.snapshot->PathEdges(target, source);
            if (!r.ok()) RaiseStatus(r.status());
            std::vector<std::string> names;
            for (FrameId id : *r) names.push_back(s.snapshot->Name(id));
            return names;
          },
          py::arg("target"), py::arg("source"),
          "The edges (child frames) between target and source, in walk order.")
      .def("__repr__", [](const PySnapshot& s) {
        return "Snapshot(revision=" + std::to_string(s.snapshot->revision()) +
               ", frames=" + std::to_string(s.snapshot->frame_count()) + ")";
      });
}

std::shared_ptr<ChangeEvent> EventCopy(const std::shared_ptr<const ChangeEvent>& e) {
  // The tree may recycle its event objects once they leave the retention window: Python gets
  // its own copy.
  return e ? std::make_shared<ChangeEvent>(*e) : nullptr;
}

void BindFrameTree(py::module_& m) {
  py::class_<FrameTree>(m, "FrameTree",
                        "The frame tree: frames with stamped history, atomic write batches, "
                        "revisions, immutable snapshots (the engine the server runs).")
      .def(py::init([](int32_t retained_revisions, int64_t retained_bytes, TimeNs history_window_ns,
                       int32_t history_max_samples, std::optional<std::function<TimeNs()>> clock) {
             if (retained_revisions < 1) throw py::value_error("retained_revisions must be >= 1");
             FrameTreeOptions options;
             options.retained_revisions = retained_revisions;
             options.retained_bytes = retained_bytes;
             options.default_history = HistoryLimits{history_window_ns, history_max_samples};
             if (clock) {
               // The tree calls the clock inside a commit: a Python error cannot unwind
               // through it. It is reported (sys.unraisablehook) and the system clock used.
               options.clock = [f = *std::move(clock)]() -> TimeNs {
                 try {
                   return f();
                 } catch (py::error_already_set& e) {
                   e.discard_as_unraisable("frametree.core.FrameTree clock");
                 } catch (const py::cast_error&) {
                   if (PyErr_WarnEx(PyExc_RuntimeWarning,
                                    "frametree.core.FrameTree: the clock did not return an int",
                                    1) < 0) {
                     PyErr_WriteUnraisable(nullptr);  // warnings made errors
                   }
                 }
                 return absl::ToUnixNanos(absl::Now());
               };
             }
             return std::make_unique<FrameTree>(std::move(options));
           }),
           py::kw_only(), py::arg("retained_revisions") = 64,
           py::arg("retained_bytes") = kDefaultRetainedBytes,
           py::arg("history_window_ns") = kDefaultHistoryWindowNs,
           py::arg("history_max_samples") = kDefaultMaxSamples, py::arg("clock") = py::none(),
           "clock: a callable returning the commit time in ns (default: the system clock).")
      .def(
          "commit",
          [](FrameTree& tree, py::iterable ops, std::optional<int64_t> expected_revision,
             std::string authority) {
            WriteBatch batch;
            for (py::handle op : ops) batch.ops.push_back(ToFrameOp(op));
            batch.expected_revision = expected_revision;
            batch.authority = std::move(authority);
            ErrorDetail detail;
            auto event = tree.Commit(std::move(batch), &detail);
            if (!event.ok()) RaiseCommitError(tree, event.status(), detail);
            return EventCopy(*event);
          },
          py::arg("ops"), py::kw_only(), py::arg("expected_revision") = py::none(),
          py::arg("authority") = "",
          "Applies PutFrame/MoveFrame/DeleteFrame operations atomically as one revision.")
      .def(
          "snapshot", [](const FrameTree& tree) { return PySnapshot{tree.snapshot()}; },
          "The newest snapshot.")
      .def(
          "snapshot_at",
          [](const FrameTree& tree, int64_t revision) {
            absl::StatusOr<std::shared_ptr<const Snapshot>> s = tree.SnapshotAt(revision);
            if (!s.ok()) RaiseStatus(s.status(), RevisionDetail(s.status(), tree.revision()));
            return PySnapshot{*std::move(s)};
          },
          py::arg("revision"), "A retained snapshot; OutOfRange when compacted or not committed.")
      .def_property_readonly("revision", &FrameTree::revision)
      .def_property_readonly("oldest_retained_revision", &FrameTree::oldest_retained_revision)
      .def_property_readonly("retained_count", &FrameTree::retained_count)
      .def(
          "changes_since",
          [](const FrameTree& tree, int64_t after_revision) {
            auto r = tree.ChangesSince(after_revision);
            if (!r.ok()) RaiseStatus(r.status(), RevisionDetail(r.status(), tree.revision()));
            std::vector<std::shared_ptr<ChangeEvent>> out;
            for (const auto& e : *r) out.push_back(EventCopy(e));
            return out;
          },
          py::arg("after_revision"), "The events of the revisions after `after_revision`.")
      .def(
          "expire_stale",
          [](FrameTree& tree, TimeNs now_ns) {
            auto r = tree.ExpireStale(now_ns);
            if (!r.ok()) RaiseStatus(r.status());
            return EventCopy(*r);
          },
          py::arg("now_ns"), "Deletes frames whose TTL elapsed; the event, or None.")
      .def(
          "lookup",
          [](const FrameTree& tree, const std::string& target, const std::string& source,
             py::handle time, const std::string& interpolation, bool include_path) {
            const std::shared_ptr<const Snapshot> s = tree.snapshot();
            return SnapshotLookup(*s, target, source, time, interpolation, include_path);
          },
          py::arg("target"), py::arg("source"), py::arg("time") = py::none(), py::kw_only(),
          py::arg("interpolation") = "sclerp", py::arg("include_path") = false,
          "Snapshot.lookup on the newest snapshot.");
}

}  // namespace

void BindTree(py::module_& m) {
  BindTimeAndResults(m);
  BindOps(m);
  BindSnapshot(m);
  BindFrameTree(m);
  // frametree._mirror hands a mirror's snapshot over in a capsule (Mirror.snapshot()).
  m.def("_snapshot_from_capsule", [](py::capsule c) {
    if (std::string(c.name() ? c.name() : "") != "frametree.Snapshot") {
      throw py::type_error("not a frametree.Snapshot capsule");
    }
    return PySnapshot{*static_cast<std::shared_ptr<const Snapshot>*>(c.get_pointer())};
  });
}

}  // namespace frametree::python
