// `frametree compose TERM...`: the product of lookups and inline poses.
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/cli_commands.h"
#include "client/cli_common.h"
#include "client/cli_flags.h"
#include "client/cli_format.h"
#include "client/client.h"
#include "client/exit_codes.h"

namespace frametree::cli {

using nlohmann::json;

namespace {

// A compose term: "T:S" (X_TS looked up) or "pose:X,Y,Z[,W,QX,QY,QZ]" (inline), with "^-1"
// appended for the inverse.
absl::StatusOr<ComposeTerm> ParseTerm(std::string text, const LookupTime& time) {
  ComposeTerm term;
  if (absl::EndsWith(text, "^-1")) {
    term.invert = true;
    text.resize(text.size() - 3);
  }
  absl::string_view view = text;
  if (absl::ConsumePrefix(&view, "pose:")) {
    std::vector<absl::string_view> parts = absl::StrSplit(view, ',');
    if (parts.size() != 3 && parts.size() != 7) {
      return absl::InvalidArgumentError(
          absl::StrCat("term '", text, "': pose:X,Y,Z or pose:X,Y,Z,W,QX,QY,QZ"));
    }
    double v[7] = {0, 0, 0, 1, 0, 0, 0};
    for (size_t i = 0; i < parts.size(); ++i) {
      absl::StatusOr<double> d = ParseDouble(parts[i], absl::StrCat("term '", text, "'"));
      if (!d.ok()) return d.status();
      v[i] = *d;
    }
    absl::StatusOr<RigidTransform> X = RigidTransform::FromRotationTranslationChecked(
        Quaternion(v[3], v[4], v[5], v[6]), Vector3(v[0], v[1], v[2]));
    if (!X.ok()) {
      return absl::InvalidArgumentError(absl::StrCat("term '", text, "': ", X.status().message()));
    }
    term.term = *X;
    return term;
  }
  std::vector<std::string> frames = absl::StrSplit(view, absl::MaxSplits(':', 1));
  if (frames.size() != 2 || frames[0].empty() || frames[1].empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "term '", text, "': TARGET:SOURCE (X_TARGET_SOURCE looked up) or pose:X,Y,Z[,W,QX,QY,QZ]"));
  }
  LookupQuery query;
  query.target = frames[0];
  query.source = frames[1];
  query.time = time;
  term.term = query;
  return term;
}

}  // namespace

int Compose(const std::vector<std::string>& args) {
  if (args.empty()) {
    return Usage(
        "compose TERM... (TERM = A:B for X_AB looked up, or pose:X,Y,Z[,W,QX,QY,QZ]; append ^-1 "
        "for the inverse) [--at=TIME | --latest_common] [--matrix]");
  }
  absl::StatusOr<LookupTime> time = TimeFromFlags();
  if (!time.ok()) return Fail(time.status());
  std::vector<ComposeTerm> terms;
  for (const std::string& arg : args) {
    absl::StatusOr<ComposeTerm> term = ParseTerm(arg, *time);
    if (!term.ok()) return Fail(term.status());
    terms.push_back(*term);
  }
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<TransformResult> result =
      (*client)->Compose(terms, absl::GetFlag(FLAGS_at_revision));
  if (!result.ok()) return Fail(result.status());
  if (absl::GetFlag(FLAGS_json)) {
    json j = TransformJson(result->X, absl::GetFlag(FLAGS_matrix));
    j["terms"] = args;
    j["revision"] = result->revision;
    PrintJson(j);
    return client::kExitOk;
  }
  std::string out = absl::StrCat(absl::StrJoin(args, " * "), "\n");
  absl::StrAppend(&out, "revision         ", result->revision, "\n");
  absl::StrAppend(&out, TransformText(result->X, absl::GetFlag(FLAGS_matrix)));
  Print(out);
  return client::kExitOk;
}

}  // namespace frametree::cli
