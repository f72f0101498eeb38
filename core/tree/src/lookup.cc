// Snapshot lookups: the allocation-free walk, the general one with its errors, time travel.
#include <algorithm>
#include <limits>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/container/inlined_vector.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/status_macros.h"
#include "internal/history.h"
#include "internal/interpolation.h"
#include "internal/path_product.h"
#include "internal/path_walk.h"
#include "internal/snapshot_data.h"

namespace frametree {

using tree_internal::CollectPath;
using tree_internal::DisconnectedError;
using tree_internal::EdgeValue;
using tree_internal::EdgeView;
using tree_internal::FinishPath;
using tree_internal::FrameNode;
using tree_internal::ProductTopDown;
using tree_internal::ResolveHistory;
using tree_internal::SampleBuffer;
using tree_internal::SaturatingSub;
using tree_internal::VisibleEnd;
using tree_internal::WalkEnd;
using tree_internal::WalkPath;
using tree_internal::WalkResult;

namespace {

using EdgeList = absl::InlinedVector<FrameId, 64>;

constexpr int kFastPathEdges = 64;  // per side; longer paths take the slow path

// Uninitialised room for one interpolated edge value.
union EdgeSlot {
  EdgeSlot() {}
  DualQuaternion value;
};

}  // namespace

bool Snapshot::ComposeFast(FrameId target, FrameId source, const LookupTime& time,
                           Interpolation interpolation, LookupResult* result) const {
  // Edge values, as pointers to stored poses (or to interpolated values kept in `buf`).
  const DualQuaternion* side_s[kFastPathEdges];
  const DualQuaternion* side_t[kFastPathEdges];
  EdgeSlot buf_s[kFastPathEdges];
  EdgeSlot buf_t[kFastPathEdges];
  int ns = 0, nt = 0;
  TimeNs newest_min = std::numeric_limits<TimeNs>::max();
  bool any_dynamic = false;
  const bool at = time.mode == LookupTime::Mode::kAt;
  // Stores the edge value of `node`; false if it has none at `time`.
  auto edge = [&](const FrameNode* node, const DualQuaternion** slot, EdgeSlot* scratch) {
    if (node->kind == FrameKind::kStatic) {
      *slot = &node->newest_pose->dual_quaternion();
      return true;
    }
    if (!at) {
      const SampleBuffer* b = node->history.buffer.get();
      if (b == nullptr) return false;
      const uint32_t size = b->size();
      any_dynamic = true;
      if (size == node->history.end) {  // nothing appended since the node was built
        newest_min = std::min(newest_min, node->newest_stamp);
        *slot = &node->newest_pose->dual_quaternion();
      } else {
        const uint32_t end = VisibleEnd(node->history, size, revision_);
        newest_min = std::min(newest_min, b->stamps()[end - 1]);
        *slot = &b->poses()[end - 1].dual_quaternion();
      }
      return true;
    }
    if (!node->history.buffer) return false;
    if (!EdgeValue(*node, ResolveHistory(*node, revision_), time, interpolation, &scratch->value)) {
      return false;
    }
    *slot = &scratch->value;
    return true;
  };
  const WalkResult walk = WalkPath(
      data().nodes, target, source,
      [&](FrameId, const FrameNode& node) {
        if (ns == kFastPathEdges || !edge(&node, &side_s[ns], &buf_s[ns])) return false;
        ++ns;
        return true;
      },
      [&](FrameId, const FrameNode& node) {
        if (nt == kFastPathEdges || !edge(&node, &side_t[nt], &buf_t[nt])) return false;
        ++nt;
        return true;
      });
  if (walk.end != WalkEnd::kJoined) return false;
  result->X_TS = FinishPath(ProductTopDown(side_t, nt), ProductTopDown(side_s, ns));
  if (at) {
    result->time_ns = time.time_ns;
  } else if (any_dynamic) {
    result->time_ns = newest_min;
  }
  return true;
}

absl::StatusOr<LookupResult> Snapshot::Lookup(absl::string_view target, absl::string_view source,
                                              LookupTime time, LookupOptions options,
                                              ErrorDetail* detail) const {
  const FrameId t = Find(target);
  if (t == kNoFrame) return NotFound(target, "target");
  const FrameId s = Find(source);
  if (s == kNoFrame) return NotFound(source, "source");
  return LookupResolved(t, s, time, options, detail);
}

absl::StatusOr<LookupResult> Snapshot::Lookup(FrameId target, FrameId source, LookupTime time,
                                              LookupOptions options, ErrorDetail* detail) const {
  if (target < 0 || target >= data().nodes.size() || !data().nodes[target].alive) {
    return absl::NotFoundError(absl::StrCat("target frame id ", target, " does not exist"));
  }
  if (source < 0 || source >= data().nodes.size() || !data().nodes[source].alive) {
    return absl::NotFoundError(absl::StrCat("source frame id ", source, " does not exist"));
  }
  return LookupResolved(target, source, time, options, detail);
}

absl::StatusOr<LookupResult> Snapshot::LookupResolved(FrameId target, FrameId source,
                                                      LookupTime time, const LookupOptions& options,
                                                      ErrorDetail* detail) const {
  LookupResult result;
  result.revision = revision_;
  if (target == source) {
    if (time.mode == LookupTime::Mode::kAt) result.time_ns = time.time_ns;
    if (options.want_path) result.path.push_back(Name(source));
    return result;
  }
  if (!options.want_path && time.mode != LookupTime::Mode::kLatestCommon &&
      ComposeFast(target, source, time, options.interpolation, &result)) {
    return result;
  }
  // The slow path: collect the path, resolve the time, report errors in walk order.
  // The path: edges from the source up to the nearest common ancestor, then from the target.
  EdgeList up_s, up_t;
  const WalkResult walk = CollectPath(data().nodes, target, source, &up_s, &up_t);
  if (walk.end == WalkEnd::kDisconnected) return DisconnectedError(*this, target, source, walk);
  const FrameId nca = walk.source_top;

  // Resolve LATEST_COMMON to a time; check for edges with no samples.
  LookupTime eval = time;
  std::optional<TimeNs> newest_min;
  bool empty_edge = false;
  if (time.mode != LookupTime::Mode::kAt) {
    for (const EdgeList* side : {&up_s, &up_t}) {
      for (FrameId e : *side) {
        const FrameNode& n = data().nodes[e];
        if (n.kind != FrameKind::kDynamic) continue;
        const EdgeView h = ResolveHistory(n, revision_);
        if (h.empty()) {
          empty_edge = true;
          continue;
        }
        const TimeNs newest = h.newest();
        if (!newest_min.has_value() || newest < *newest_min) newest_min = newest;
      }
    }
    result.time_ns = newest_min;
    if (time.mode == LookupTime::Mode::kLatestCommon && newest_min.has_value()) {
      eval = LookupTime::At(*newest_min);
    }
  } else {
    result.time_ns = time.time_ns;
  }

  // Evaluate and compose: X_NS = X_N,a_k ... X_a_1,S (left-multiplying while walking up).
  EdgeList offending;
  // Edge values in walk order, composed below as the fast walk composes them (ProductTopDown).
  std::vector<DualQuaternion> values_s, values_t;
  DualQuaternion X_PC;
  if (!empty_edge) {
    for (FrameId e : up_s) {
      if (EdgeValue(data().nodes[e], ResolveHistory(data().nodes[e], revision_), eval,
                    options.interpolation, &X_PC)) {
        values_s.push_back(X_PC);
      } else {
        offending.push_back(e);
      }
    }
    for (FrameId e : up_t) {
      if (EdgeValue(data().nodes[e], ResolveHistory(data().nodes[e], revision_), eval,
                    options.interpolation, &X_PC)) {
        values_t.push_back(X_PC);
      } else {
        offending.push_back(e);
      }
    }
  } else {
    for (const EdgeList* side : {&up_s, &up_t}) {
      for (FrameId e : *side) {
        if (data().nodes[e].kind == FrameKind::kDynamic &&
            ResolveHistory(data().nodes[e], revision_).empty()) {
          offending.push_back(e);
        }
      }
    }
  }
  if (!offending.empty()) {
    const FrameNode& n = data().nodes[offending[0]];
    const EdgeView h = ResolveHistory(n, revision_);
    const std::string& edge = Name(offending[0]);
    const std::string parent = n.parent == kNoFrame ? "" : Name(n.parent);
    std::string message = absl::StrCat("lookup of X_", Name(target), "_", Name(source));
    std::optional<TimeNs> used;
    if (eval.mode == LookupTime::Mode::kAt) {
      used = eval.time_ns;
      absl::StrAppend(&message, " at t = ", eval.time_ns, " ns");
      if (time.mode == LookupTime::Mode::kLatestCommon) {
        absl::StrAppend(&message, " (the latest common time of the path)");
      }
    } else {
      absl::StrAppend(&message, " (",
                      time.mode == LookupTime::Mode::kLatest ? "latest" : "latest common", ")");
    }
    absl::StrAppend(&message, ": edge '", edge, "' (parent '", parent, "') ");
    if (h.empty()) {
      absl::StrAppend(&message, "has no samples");
    } else {
      const TimeNs first = h.oldest(), last = h.newest();
      absl::StrAppend(&message, "has samples in [", first, ", ", last, "] ns; t is ",
                      eval.time_ns < first ? "before its first" : "after its last", " sample by ",
                      eval.time_ns < first ? SaturatingSub(first, eval.time_ns)
                                           : SaturatingSub(eval.time_ns, last),
                      " ns");
    }
    std::vector<std::string> names;
    for (FrameId e : offending) names.push_back(Name(e));
    if (names.size() > 1) {
      absl::StrAppend(&message, "; out-of-range edges in walk order: ", absl::StrJoin(names, ", "));
    }
    absl::StrAppend(&message, " (revision ", revision_, ")");
    if (detail != nullptr) {
      detail->frame = edge;
      detail->edges = std::move(names);
      detail->time_ns = used;
      if (!h.empty()) {
        detail->available_from = h.oldest();
        detail->available_until = h.newest();
      }
    }
    return absl::OutOfRangeError(message);
  }
  std::vector<const DualQuaternion*> ptrs;
  for (const DualQuaternion& v : values_s) ptrs.push_back(&v);
  for (const DualQuaternion& v : values_t) ptrs.push_back(&v);
  const int ns = static_cast<int>(values_s.size());
  result.X_TS = FinishPath(ProductTopDown(ptrs.data() + ns, static_cast<int>(values_t.size())),
                           ProductTopDown(ptrs.data(), ns));
  if (options.want_path) {
    for (FrameId e : up_s) result.path.push_back(Name(e));
    result.path.push_back(Name(nca));
    for (auto it = up_t.rbegin(); it != up_t.rend(); ++it) result.path.push_back(Name(*it));
  }
  return result;
}

absl::StatusOr<LookupResult> Snapshot::LookupTimeTravel(
    absl::string_view target, LookupTime target_time, absl::string_view source,
    LookupTime source_time, absl::string_view fixed, LookupOptions options,
    ErrorDetail* detail) const {
  const FrameId t = Find(target);
  if (t == kNoFrame) return NotFound(target, "target");
  const FrameId s = Find(source);
  if (s == kNoFrame) return NotFound(source, "source");
  const FrameId f = Find(fixed);
  if (f == kNoFrame) return NotFound(fixed, "fixed");
  FRAMETREE_ASSIGN_OR_RETURN(LookupResult X_TF, LookupResolved(t, f, target_time, options, detail));
  FRAMETREE_ASSIGN_OR_RETURN(LookupResult X_FS, LookupResolved(f, s, source_time, options, detail));
  LookupResult result;
  result.revision = revision_;
  result.X_TS = X_TF.X_TS * X_FS.X_TS;
  result.time_ns = X_TF.time_ns;
  result.source_time_ns = X_FS.time_ns;
  if (options.want_path) {
    result.path = std::move(X_FS.path);  // source .. fixed
    result.path.insert(result.path.end(), X_TF.path.begin() + 1, X_TF.path.end());  // .. target
  }
  return result;
}

absl::StatusOr<std::vector<FrameId>> Snapshot::PathEdges(absl::string_view target,
                                                         absl::string_view source) const {
  const FrameId t = Find(target);
  if (t == kNoFrame) return NotFound(target, "target");
  const FrameId s = Find(source);
  if (s == kNoFrame) return NotFound(source, "source");
  std::vector<FrameId> up_s, up_t;
  const WalkResult walk = CollectPath(data().nodes, t, s, &up_s, &up_t);
  if (walk.end == WalkEnd::kDisconnected) return DisconnectedError(*this, t, s, walk);
  up_s.insert(up_s.end(), up_t.begin(), up_t.end());
  return up_s;
}

}  // namespace frametree
