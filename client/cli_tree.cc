// `frametree tree [ROOT]`: the forest or a subtree, indented or as Graphviz dot.
#include <algorithm>
#include <cstdio>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "client/cli_commands.h"
#include "client/cli_common.h"
#include "client/cli_flags.h"
#include "client/cli_format.h"
#include "client/client.h"
#include "client/exit_codes.h"

namespace frametree::cli {

using nlohmann::json;

namespace {

std::string DotQuote(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '\n') {
      out += "\\n";  // DOT's line break inside a label
      continue;
    }
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

}  // namespace

int Tree(const std::vector<std::string>& args) {
  if (args.size() > 1) return Usage("tree [ROOT] [--dot] [--at_revision=R]");
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  const std::string root = args.empty() ? "" : args[0];
  absl::StatusOr<FrameList> list = (*client)->ListFrames(root, absl::GetFlag(FLAGS_at_revision));
  if (!list.ok()) return Fail(list.status());
  if (absl::GetFlag(FLAGS_json)) {
    json frames = json::array();
    for (const FrameInfo& f : list->frames) frames.push_back(FrameJson(f));
    PrintJson({{"revision", list->revision}, {"frames", frames}});
    return client::kExitOk;
  }
  // Children by parent, sorted by name (the server lists parents first).
  std::map<std::string, std::vector<const FrameInfo*>> children;
  std::vector<const FrameInfo*> tops;
  std::map<std::string, const FrameInfo*> by_name;
  for (const FrameInfo& f : list->frames) by_name[f.name] = &f;
  for (const FrameInfo& f : list->frames) {
    if (f.parent.empty() || !by_name.contains(f.parent)) {
      tops.push_back(&f);
    } else {
      children[f.parent].push_back(&f);
    }
  }
  const auto by_frame_name = [](const FrameInfo* a, const FrameInfo* b) {
    return a->name < b->name;
  };
  std::sort(tops.begin(), tops.end(), by_frame_name);
  for (auto& [name, kids] : children) std::sort(kids.begin(), kids.end(), by_frame_name);
  std::string out;
  if (absl::GetFlag(FLAGS_dot)) {
    absl::StrAppend(&out, "digraph frametree {\n  // revision ", list->revision,
                    "; an edge P -> C is X_PC\n  node [shape=box];\n");
    for (const FrameInfo& f : list->frames) {
      absl::StrAppend(&out, "  ", DotQuote(f.name), ";\n");
    }
    for (const FrameInfo& f : list->frames) {
      if (f.parent.empty() || !by_name.contains(f.parent)) continue;
      const RigidTransform X = f.X_PC.Canonicalized();
      absl::StrAppend(&out, "  ", DotQuote(f.parent), " -> ", DotQuote(f.name), " [label=",
                      DotQuote(absl::StrCat(KindName(f.kind), "\nt=", Vec(X.translation(), 3),
                                            "\nq=", Quat(X.rotation(), 4))),
                      f.kind == FrameKind::kDynamic ? ", style=dashed" : "", "];\n");
    }
    absl::StrAppend(&out, "}\n");
    Print(out);
    return client::kExitOk;
  }
  std::function<void(const FrameInfo&, const std::string&, bool, bool)> emit =
      [&](const FrameInfo& f, const std::string& prefix, bool last, bool top) {
        std::string line = top ? "" : absl::StrCat(prefix, last ? "└── " : "├── ");
        absl::StrAppend(&line, f.name);
        if (top && f.parent.empty()) {
          absl::StrAppend(&line, "  (root)");
        } else {
          absl::StrAppend(&line, "  ", KindName(f.kind), "  ", PoseSummary(f.X_PC));
          if (f.kind == FrameKind::kDynamic) {
            absl::StrAppend(&line, "  ", f.sample_count,
                            f.sample_count == 1 ? " sample" : " samples");
            if (f.newest_stamp_ns)
              absl::StrAppend(&line, ", newest ", FormatTime(*f.newest_stamp_ns));
          }
        }
        absl::StrAppend(&out, line, "\n");
        const std::string child_prefix = top ? "" : absl::StrCat(prefix, last ? "    " : "│   ");
        const std::vector<const FrameInfo*>& kids = children[f.name];
        for (size_t i = 0; i < kids.size(); ++i) {
          emit(*kids[i], child_prefix, i + 1 == kids.size(), false);
        }
      };
  for (const FrameInfo* f : tops) emit(*f, "", true, true);
  if (list->frames.empty()) absl::StrAppend(&out, "(no frames)\n");
  absl::StrAppend(&out, "(revision ", list->revision, ", ", list->frames.size(),
                  list->frames.size() == 1 ? " frame)\n" : " frames)\n");
  Print(out);
  return client::kExitOk;
}

}  // namespace frametree::cli
