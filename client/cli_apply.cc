// `frametree apply TARGET SOURCE`: points of SOURCE expressed in TARGET.
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/ascii.h"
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

// Points "x,y,z" (or "x y z"), one per line; blank lines and '#' comments skipped.
absl::Status ReadPoints(std::istream& in, const std::string& name, std::vector<Vector3>* points) {
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    absl::string_view s = absl::StripAsciiWhitespace(line);
    if (s.empty() || s[0] == '#') continue;
    std::string normalised(s);
    for (char& c : normalised) {
      if (c == ' ' || c == '\t' || c == ';') c = ',';
    }
    std::vector<std::string> parts = absl::StrSplit(normalised, ',', absl::SkipEmpty());
    absl::StatusOr<Vector3> p = ParseVector3(absl::StrJoin(parts, ","), absl::StrCat(name, ":", n));
    if (!p.ok()) return p.status();
    points->push_back(*p);
  }
  return absl::OkStatus();
}

}  // namespace

int Apply(const std::vector<std::string>& args) {
  const char* synopsis =
      "apply TARGET SOURCE [X,Y,Z...] [--csv=FILE|-] [--at=TIME | --latest_common] (no points "
      "given: read them from stdin)";
  if (args.size() < 2) return Usage(synopsis);
  absl::StatusOr<LookupTime> time = TimeFromFlags();
  if (!time.ok()) return Fail(time.status());
  std::vector<Vector3> points;
  for (size_t i = 2; i < args.size(); ++i) {
    absl::StatusOr<Vector3> p = ParseVector3(args[i], "point");
    if (!p.ok()) return Fail(p.status());
    points.push_back(*p);
  }
  const std::string csv = absl::GetFlag(FLAGS_csv);
  if (!csv.empty() && csv != "-") {
    std::ifstream in(csv);
    if (!in) return Fail(absl::NotFoundError(absl::StrCat("cannot read '", csv, "'")));
    if (absl::Status s = ReadPoints(in, csv, &points); !s.ok()) return Fail(s);
  } else if (csv == "-" || args.size() == 2) {
    if (absl::Status s = ReadPoints(std::cin, "stdin", &points); !s.ok()) return Fail(s);
  }
  LookupQuery query;
  query.target = args[0];
  query.source = args[1];
  query.time = *time;
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<ApplyResult> result =
      (*client)->Apply(ComposeTerm{query, false}, points, {}, {}, absl::GetFlag(FLAGS_at_revision));
  if (!result.ok()) return Fail(result.status());
  if (absl::GetFlag(FLAGS_json)) {
    json out = json::array();
    for (const Vector3& p : result->points_A) out.push_back(json::array({p.x, p.y, p.z}));
    PrintJson({{"target", query.target},
               {"source", query.source},
               {"revision", result->revision},
               {"points", out}});
    return client::kExitOk;
  }
  std::string out;
  for (const Vector3& p : result->points_A) {
    absl::StrAppend(&out, Num(p.x), ",", Num(p.y), ",", Num(p.z), "\n");
  }
  Print(out);
  return client::kExitOk;
}

}  // namespace frametree::cli
