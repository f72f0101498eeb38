// `tree` and `timed_tree` cases, evaluated through the FrameTree itself: the case's frames go
// in as one PutFrame batch (as the PutFrames RPC would send them), each query is a Lookup on
// the committed snapshot, and the answer (pose, time used, or OUT_OF_RANGE with its edge) is
// compared with the expected values. Time is int64 ns: only `stamp_ns` / `time_ns` are read.
#include "tree_cases.h"

#include <algorithm>
#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "frametree/core/frame_tree.h"
#include "frametree/core/rigid_transform.h"

namespace frametree::conformance {
namespace {

CaseOutcome Fail(std::string detail) { return CaseOutcome{false, std::move(detail)}; }

// Parents before children, whatever the order in the file. A frame whose parent never appears
// (or that is on a cycle) makes the case invalid: INVALID_ARGUMENT naming it and its parent.
absl::StatusOr<std::vector<const nlohmann::json*>> ParentsFirst(const nlohmann::json& frames) {
  std::vector<const nlohmann::json*> pending, out;
  for (const nlohmann::json& f : frames) pending.push_back(&f);
  std::set<std::string> done;
  while (!pending.empty()) {
    std::vector<const nlohmann::json*> next;
    for (const nlohmann::json* f : pending) {
      const nlohmann::json& parent = f->at("parent");
      if (parent.is_null() || done.count(parent.get<std::string>()) > 0) {
        out.push_back(f);
        done.insert(f->at("name").get<std::string>());
      } else {
        next.push_back(f);
      }
    }
    if (next.size() == pending.size()) {
      std::vector<std::string> orphans;
      for (const nlohmann::json* f : next) {
        orphans.push_back(absl::StrCat("'", f->at("name").get<std::string>(), "' (parent '",
                                       f->at("parent").get<std::string>(), "')"));
      }
      return absl::InvalidArgumentError(
          absl::StrCat("frames whose parent never appears or that form a cycle: ",
                       absl::StrJoin(orphans, ", ")));
    }
    pending = std::move(next);
  }
  return out;
}

// One PutFrame batch for the case's frames. Roots are stored with their given pose too (the
// files give the identity); a root's pose is never on a lookup path.
absl::StatusOr<WriteBatch> BatchFromFrames(const nlohmann::json& frames) {
  WriteBatch batch;
  batch.authority = "frametree-vectors";
  absl::StatusOr<std::vector<const nlohmann::json*>> ordered = ParentsFirst(frames);
  if (!ordered.ok()) return ordered.status();
  for (const nlohmann::json* f : *ordered) {
    PutFrame put;
    put.name = f->at("name").get<std::string>();
    if (!f->at("parent").is_null()) put.parent = f->at("parent").get<std::string>();
    const bool dynamic = f->contains("type") && f->at("type").get<std::string>() == "dynamic";
    if (dynamic) {
      put.kind = FrameKind::kDynamic;
      for (const nlohmann::json& s : f->at("samples")) {
        absl::StatusOr<RigidTransform> X = PoseFromJson(s);
        if (!X.ok()) return X.status();
        put.poses.push_back(PoseInput{s.at("stamp_ns").get<int64_t>(), *X});
      }
      // The files' edges span up to 10 s and 6 samples: keep all of them whatever the
      // defaults.
      put.history = HistoryLimits{INT64_MAX / 2, 1000};
    } else {
      absl::StatusOr<RigidTransform> X = PoseFromJson(*f);
      if (!X.ok()) return X.status();
      put.poses.push_back(PoseInput{std::nullopt, *X});
    }
    batch.ops.push_back(std::move(put));
  }
  return batch;
}

// Builds the tree of one case; the snapshot of its single revision.
absl::StatusOr<std::shared_ptr<const Snapshot>> BuildTree(FrameTree& tree,
                                                          const nlohmann::json& frames) {
  absl::StatusOr<WriteBatch> batch = BatchFromFrames(frames);
  if (!batch.ok()) return batch.status();
  absl::StatusOr<std::shared_ptr<const ChangeEvent>> event = tree.Commit(*std::move(batch));
  if (!event.ok()) return event.status();
  return tree.snapshot();
}

CaseOutcome EvaluateStaticTree(const nlohmann::json& test_case) {
  const nlohmann::json& input = test_case.at("input");
  const Tolerance tol = ToleranceFromJson(test_case.at("tol"));
  FrameTree tree;
  absl::StatusOr<std::shared_ptr<const Snapshot>> snap = BuildTree(tree, input.at("frames"));
  if (!snap.ok()) return Fail(absl::StrCat("commit: ", snap.status().ToString()));
  const nlohmann::json& queries = input.at("queries");
  const nlohmann::json& results = test_case.at("expected").at("results");
  if (queries.size() != results.size()) return Fail("queries and results differ in number");
  for (size_t i = 0; i < queries.size(); ++i) {
    const std::string source = queries[i].at("source").get<std::string>();
    const std::string target = queries[i].at("target").get<std::string>();
    absl::StatusOr<LookupResult> got = (*snap)->Lookup(target, source);
    if (!got.ok()) {
      return Fail(
          absl::StrCat("query ", i, " (", target, " <- ", source, "): ", got.status().ToString()));
    }
    const nlohmann::json& expected = results[i];
    if (auto err = ComparePose(got->X_TS, expected.at("pose"), tol)) {
      return Fail(absl::StrCat("query ", i, " (", target, " <- ", source, "): ", *err));
    }
    const Vector3 p = got->X_TS * Vector3FromJson(queries[i].at("point"));
    const double scale = Vector3FromJson(expected.at("point")).Norm();
    if (auto err = ComparePoint(p, expected.at("point"), tol, scale)) {
      return Fail(absl::StrCat("query ", i, " point: ", *err));
    }
  }
  return CaseOutcome{true, ""};
}

std::optional<int64_t> OptionalNs(const nlohmann::json& v) {
  if (v.is_null()) return std::nullopt;
  return v.get<int64_t>();
}

std::string NsText(const std::optional<int64_t>& t) {
  return t.has_value() ? absl::StrCat(*t) : "null";
}

// One timed query: both interpolation methods against `pose` and `expected_slerp_lerp`, or the
// OUT_OF_RANGE expectation.
std::optional<std::string> CheckTimedQuery(const Snapshot& snap, const nlohmann::json& query,
                                           const nlohmann::json& expected, const Tolerance& tol) {
  const std::string source = query.at("source").get<std::string>();
  const std::string target = query.at("target").get<std::string>();
  const std::string mode = query.at("mode").get<std::string>();
  LookupTime time;
  if (mode == "at") {
    time = LookupTime::At(query.at("time_ns").get<int64_t>());
  } else if (mode == "latest") {
    time = LookupTime::Latest();
  } else if (mode == "latest_common") {
    time = LookupTime::LatestCommon();
  } else {
    return absl::StrCat("unknown query mode '", mode, "'");
  }
  const std::string what =
      absl::StrCat(target, " <- ", source, " ", mode,
                   mode == "at" ? absl::StrCat(" ", NsText(time.time_ns)) : "");
  for (const Interpolation method : {Interpolation::kScLerp, Interpolation::kSlerpLerp}) {
    const char* method_name = method == Interpolation::kScLerp ? "sclerp" : "slerp+lerp";
    ErrorDetail error;
    absl::StatusOr<LookupResult> got =
        snap.Lookup(target, source, time, LookupOptions{method}, &error);
    if (expected.contains("error")) {
      if (got.ok()) {
        return absl::StrCat(what, " (", method_name, "): expected ",
                            expected.at("error").get<std::string>(), ", got a pose");
      }
      if (got.status().code() != absl::StatusCode::kOutOfRange) {
        return absl::StrCat(what, ": expected OUT_OF_RANGE, got ", got.status().ToString());
      }
      std::optional<ErrorDetail> detail = error;
      if (!detail.has_value() || detail->edges.empty()) {
        return absl::StrCat(what, ": OUT_OF_RANGE without edge detail: ", got.status().ToString());
      }
      std::set<std::string> allowed;
      for (const nlohmann::json& e : expected.at("edges")) allowed.insert(e.get<std::string>());
      if (allowed.count(detail->edges[0]) == 0) {
        return absl::StrCat(what, ": OUT_OF_RANGE names edge '", detail->edges[0],
                            "', expected one of [", absl::StrJoin(allowed, ", "), "]");
      }
      // The reported edges must be exactly the offending set, in walk order.
      std::vector<std::string> want;
      for (const nlohmann::json& e : expected.at("edges")) want.push_back(e.get<std::string>());
      if (detail->edges != want) {
        return absl::StrCat(what, ": OUT_OF_RANGE edges [", absl::StrJoin(detail->edges, ", "),
                            "], expected [", absl::StrJoin(want, ", "), "]");
      }
      const std::optional<int64_t> want_time = OptionalNs(expected.at("time_used_ns"));
      if (detail->time_ns != want_time) {
        return absl::StrCat(what, ": OUT_OF_RANGE at time ", NsText(detail->time_ns), ", expected ",
                            NsText(want_time));
      }
      continue;
    }
    if (!got.ok()) return absl::StrCat(what, " (", method_name, "): ", got.status().ToString());
    const nlohmann::json& want_pose =
        method == Interpolation::kScLerp ? expected.at("pose") : expected.at("expected_slerp_lerp");
    if (auto err = ComparePose(got->X_TS, want_pose, tol)) {
      return absl::StrCat(what, " (", method_name, "): ", *err);
    }
    // Time used: exact for latest_common; for "at" the query time.
    if (mode != "latest") {
      const std::optional<int64_t> want_time = OptionalNs(expected.at("time_used_ns"));
      if (got->time_ns != want_time) {
        return absl::StrCat(what, ": time used ", NsText(got->time_ns), ", expected ",
                            NsText(want_time));
      }
    }
  }
  return std::nullopt;
}

CaseOutcome EvaluateTimedTree(const nlohmann::json& test_case) {
  const nlohmann::json& input = test_case.at("input");
  const Tolerance tol = ToleranceFromJson(test_case.at("tol"));
  FrameTree tree;
  absl::StatusOr<std::shared_ptr<const Snapshot>> snap = BuildTree(tree, input.at("frames"));
  if (!snap.ok()) return Fail(absl::StrCat("commit: ", snap.status().ToString()));
  const nlohmann::json& queries = input.at("queries");
  const nlohmann::json& results = test_case.at("expected").at("results");
  if (queries.size() != results.size()) return Fail("queries and results differ in number");
  for (size_t i = 0; i < queries.size(); ++i) {
    if (auto err = CheckTimedQuery(**snap, queries[i], results[i], tol)) {
      return Fail(absl::StrCat("query ", i, ": ", *err));
    }
  }
  return CaseOutcome{true, ""};
}

}  // namespace

bool IsTreeKind(const std::string& kind) { return kind == "tree" || kind == "timed_tree"; }

CaseOutcome EvaluateTreeCase(const nlohmann::json& test_case) {
  if (test_case.at("kind").get<std::string>() == "timed_tree") return EvaluateTimedTree(test_case);
  return EvaluateStaticTree(test_case);
}

}  // namespace frametree::conformance
