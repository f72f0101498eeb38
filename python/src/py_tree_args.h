// Arguments of the tree's reads and writes from Python (transforms, lookup times, interpolation
// names, batch operations), and the errors of the core's tree as frametree.errors exceptions
// with an ErrorDetail built from the core's own (frame, edge, time range, revision).
#ifndef FRAMETREE_PYTHON_PY_TREE_ARGS_H_
#define FRAMETREE_PYTHON_PY_TREE_ARGS_H_

#include <pybind11/pybind11.h>

#include <optional>
#include <string>

#include "absl/status/status.h"
#include "frametree/core/error_detail.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/rigid_transform.h"

namespace frametree::python {

namespace py = pybind11;

// A core.RigidTransform, or an object with `.core` holding one (frametree.Transform);
// TypeError naming `name` otherwise.
RigidTransform ToRigidTransform(py::handle obj, const char* name);

// "latest", "latest_common" or "at".
const char* LookupTimeModeName(LookupTime::Mode mode);
// None / "latest" -> latest, "latest_common", an int (ns since the epoch) or a numpy integer ->
// at; a core.LookupTime as it is; anything else through frametree.times.to_ns (datetime,
// numpy.datetime64) when that module is there. ValueError / TypeError naming `name`.
LookupTime ToLookupTime(py::handle obj, const char* name);
// A time in ns (int, numpy integer, or via frametree.times.to_ns).
TimeNs ToTimeNs(py::handle obj, const char* name);
// "sclerp" or "slerp_lerp"; ValueError otherwise.
Interpolation ParseInterpolation(const std::string& name);

// core.PutFrame / MoveFrame / DeleteFrame; TypeError otherwise.
FrameOp ToFrameOp(py::handle op);

// A serialized frametree.v1.ErrorDetail (frametree.v1.frametree_pb2), or none when the stubs
// are not importable. Fields left unset are not sent.
struct WireDetail {
  std::string frame;
  std::string edge;
  std::string field;
  std::optional<TimeNs> available_from;
  std::optional<TimeNs> available_until;
  std::optional<TimeNs> requested_time;
  int64_t revision = 0;
};
std::optional<std::string> SerializeDetail(const absl::Status& status, const WireDetail& detail);
// The detail of an error about a revision (OUT_OF_RANGE of snapshot_at): the tree's revision.
std::optional<std::string> RevisionDetail(const absl::Status& status, int64_t revision);

// A lookup's error on `snapshot` (the fields as the server's lookups fill them: the frame not
// found and its argument, or the edge out of range with its interval and the time asked;
// `at_time`: the lookup asked for a time, rather than a mode that chose one).
[[noreturn]] void RaiseLookupError(const Snapshot& snapshot, const absl::Status& status,
                                   const ErrorDetail& core_detail, const std::string& target,
                                   const std::string& source, const std::string& fixed,
                                   bool at_time);
// An error about one frame (get_frame, list_frames' root): the frame and the argument's name.
[[noreturn]] void RaiseFrameError(const Snapshot& snapshot, const absl::Status& status,
                                  const std::string& frame, const char* field);
// A commit's error: the frame and the operation's field ("ops[2].parent", "ops[0].poses[1]").
[[noreturn]] void RaiseCommitError(const FrameTree& tree, const absl::Status& status,
                                   const ErrorDetail& core_detail);

}  // namespace frametree::python

#endif  // FRAMETREE_PYTHON_PY_TREE_ARGS_H_
