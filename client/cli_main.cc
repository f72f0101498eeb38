// frametree: the command-line client. Human-readable output by default, --json for scripts
// (one JSON object per result or event). Every error prints "frametree: CODE: message" and exits
// with the code of its class (client/exit_codes.h).
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/reflection.h"
#include "absl/flags/usage.h"
#include "absl/flags/usage_config.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "absl/time/time.h"
#include "client/cli_format.h"
#include "client/cli_load.h"
#include "client/client.h"
#include "client/exit_codes.h"

namespace {

std::string Env(const char* name, const char* fallback = "") {
  const char* env = std::getenv(name);
  return env != nullptr && *env != '\0' ? env : fallback;
}
std::string DefaultServer() { return Env("FRAMETREE_SERVER", "127.0.0.1:50051"); }

}  // namespace

// Global flags.
ABSL_FLAG(std::string, server, DefaultServer(),
          "Server address: HOST:PORT or unix:/path (default: $FRAMETREE_SERVER, else "
          "127.0.0.1:50051).");
ABSL_FLAG(std::string, ca, Env("FRAMETREE_CA"),
          "TLS: PEM CA certificate(s) to verify the server with (default: $FRAMETREE_CA). "
          "Giving --ca, --cert or --tls turns TLS on.");
ABSL_FLAG(std::string, cert, Env("FRAMETREE_CERT"),
          "mTLS: PEM client certificate chain (default: $FRAMETREE_CERT); needs --key.");
ABSL_FLAG(std::string, key, Env("FRAMETREE_KEY"),
          "mTLS: PEM private key of --cert (default: $FRAMETREE_KEY).");
ABSL_FLAG(bool, tls, false, "TLS, trusting the system's CA certificates (without --ca).");
ABSL_FLAG(std::string, tls_server_name, Env("FRAMETREE_TLS_SERVER_NAME"),
          "TLS: the name to expect in the server's certificate (default: "
          "$FRAMETREE_TLS_SERVER_NAME, else the host of --server).");
ABSL_FLAG(std::string, token_file, Env("FRAMETREE_TOKEN_FILE"),
          "A file holding the bearer token to send (default: $FRAMETREE_TOKEN_FILE; the token "
          "itself may also come from $FRAMETREE_TOKEN). Never give a token on the command line.");
ABSL_FLAG(absl::Duration, timeout, absl::Seconds(5),
          "Deadline of each call, retries of reads included (watch: see --duration).");
ABSL_FLAG(bool, json, false, "Print one JSON object per result or event, for scripts.");
// put / load / delete.
ABSL_FLAG(std::string, parent, "", "put: the parent frame (none: a root).");
ABSL_FLAG(std::string, translation, "0,0,0", "put: X,Y,Z of the frame's origin in the parent, m.");
ABSL_FLAG(std::string, quaternion, "", "put: rotation as W,X,Y,Z (Hamilton, unit).");
ABSL_FLAG(std::string, rpy, "",
          "put: rotation as ROLL,PITCH,YAW (R = Rz(yaw) Ry(pitch) Rx(roll)); radians, or degrees "
          "with --degrees.");
ABSL_FLAG(std::string, axis_angle, "",
          "put: rotation as AX,AY,AZ,ANGLE (axis normalised); radians, or degrees with --degrees.");
ABSL_FLAG(bool, degrees, false, "put: --rpy and --axis_angle angles are in degrees.");
ABSL_FLAG(bool, static, false, "put: a static frame (default: a dynamic frame's sample).");
ABSL_FLAG(std::string, stamp, "",
          "put: the sample's time: now, RFC 3339 or seconds since the epoch (default: the "
          "server's commit time).");
ABSL_FLAG(std::string, authority, "", "put/load/delete: who makes the change.");
ABSL_FLAG(bool, recursive, false, "delete: delete whole subtrees.");
// reads.
ABSL_FLAG(int64_t, at_revision, 0,
          "get/tree/lookup/apply/compose: read this revision (0 = newest).");
ABSL_FLAG(bool, dot, false, "tree: print Graphviz dot instead of an indented tree.");
ABSL_FLAG(std::string, at, "",
          "lookup/apply/compose/watch: evaluate dynamic frames at this time (now, RFC 3339 or "
          "seconds since the epoch) instead of at their newest samples.");
ABSL_FLAG(bool, latest_common, false,
          "lookup/apply/compose/watch: at the newest time every dynamic frame on the path covers "
          "(tf2's time 0).");
ABSL_FLAG(bool, matrix, false, "lookup/compose: print the 4x4 matrix too.");
ABSL_FLAG(bool, path, false, "lookup: print the frames on the path.");
ABSL_FLAG(std::string, csv, "", "apply: read points (x,y,z per line) from this file; - = stdin.");
// watch.
ABSL_FLAG(int64_t, count, 0, "watch: stop after this many events (0 = no limit).");
ABSL_FLAG(absl::Duration, duration, absl::InfiniteDuration(), "watch: stop after this long.");
ABSL_FLAG(int64_t, from_revision, 0,
          "watch (tree): deliver the revisions after this one (0 = the current tree first).");
ABSL_FLAG(std::string, root, "", "watch (tree): only this subtree.");

namespace frametree::cli {
namespace {

using nlohmann::json;

// ------------------------------------------------------------------------------ plumbing

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "frametree: %s: %s\n", StatusCodeName(status.code()),
               std::string(status.message()).c_str());
  return client::ExitCodeFor(static_cast<grpc::StatusCode>(status.code()));
}

int Usage(const std::string& synopsis) {
  std::fprintf(stderr, "frametree: usage: frametree %s\n", synopsis.c_str());
  return client::kExitUsage;
}

void Print(const std::string& text) { std::fwrite(text.data(), 1, text.size(), stdout); }
void PrintJson(const json& j) { std::printf("%s\n", j.dump().c_str()); }

absl::StatusOr<std::unique_ptr<Client>> Connect() {
  ClientOptions options;
  options.default_timeout = absl::GetFlag(FLAGS_timeout);
  options.authority = absl::GetFlag(FLAGS_authority);
  const std::string ca = absl::GetFlag(FLAGS_ca), cert = absl::GetFlag(FLAGS_cert),
                    key = absl::GetFlag(FLAGS_key);
  if (absl::GetFlag(FLAGS_tls) || !ca.empty() || !cert.empty() || !key.empty()) {
    absl::StatusOr<client::TlsOptions> tls = client::LoadTls(ca, cert, key);
    if (!tls.ok()) return tls.status();
    options.channel.tls = *std::move(tls);
    options.channel.tls.server_name = absl::GetFlag(FLAGS_tls_server_name);
  }
  if (const std::string file = absl::GetFlag(FLAGS_token_file); !file.empty()) {
    std::ifstream in(file);
    if (!in) {
      return absl::InvalidArgumentError(absl::StrCat("--token_file: cannot read '", file, "'"));
    }
    std::getline(in, options.token);
    options.token = std::string(absl::StripAsciiWhitespace(options.token));
    if (options.token.empty()) {
      return absl::InvalidArgumentError(absl::StrCat("--token_file: '", file, "' is empty"));
    }
  } else {
    options.token = Env("FRAMETREE_TOKEN");
  }
  return Client::Connect(absl::GetFlag(FLAGS_server), options);
}

// --at / --latest_common as a LookupTime.
absl::StatusOr<LookupTime> TimeFromFlags() {
  const std::string at = absl::GetFlag(FLAGS_at);
  if (!at.empty() && absl::GetFlag(FLAGS_latest_common)) {
    return absl::InvalidArgumentError("give --at or --latest_common, not both");
  }
  if (absl::GetFlag(FLAGS_latest_common)) return LookupTime::LatestCommon();
  if (at.empty()) return LookupTime::Latest();
  absl::StatusOr<TimeNs> t = ParseTime(at, "--at");
  if (!t.ok()) return t.status();
  return LookupTime::At(*t);
}

std::string TimeText(const std::optional<TimeNs>& t) {
  return t ? FormatTime(*t) : std::string("latest (no dynamic frame on the path)");
}

// ------------------------------------------------------------------------------ writes

int Put(const std::vector<std::string>& args) {
  const char* synopsis =
      "put NAME [--parent=P] [--translation=X,Y,Z] [--quaternion=W,X,Y,Z | --rpy=R,P,Y | "
      "--axis_angle=AX,AY,AZ,ANGLE [--degrees]] [--static] [--stamp=TIME]";
  if (args.size() != 1) return Usage(synopsis);
  absl::StatusOr<Vector3> t = ParseVector3(absl::GetFlag(FLAGS_translation), "--translation");
  if (!t.ok()) return Fail(t.status());
  absl::StatusOr<Quaternion> r =
      ParseRotation({absl::GetFlag(FLAGS_quaternion), absl::GetFlag(FLAGS_rpy),
                     absl::GetFlag(FLAGS_axis_angle), absl::GetFlag(FLAGS_degrees)});
  if (!r.ok()) return Fail(r.status());
  PutFrame put;
  put.name = args[0];
  put.parent = absl::GetFlag(FLAGS_parent);
  // A root has no pose to sample: it is static.
  put.kind =
      absl::GetFlag(FLAGS_static) || put.parent.empty() ? FrameKind::kStatic : FrameKind::kDynamic;
  PoseInput pose{std::nullopt, RigidTransform::FromRotationTranslation(*r, *t)};
  if (!absl::GetFlag(FLAGS_stamp).empty()) {
    if (put.kind == FrameKind::kStatic) {
      return Fail(absl::InvalidArgumentError("--stamp applies to dynamic frames (no --static)"));
    }
    absl::StatusOr<TimeNs> stamp = ParseTime(absl::GetFlag(FLAGS_stamp), "--stamp");
    if (!stamp.ok()) return Fail(stamp.status());
    pose.stamp_ns = *stamp;
  }
  put.poses.push_back(pose);
  WriteBatch batch;
  batch.ops.push_back(put);
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<WriteResult> result = (*client)->PutFrames(batch);
  if (!result.ok()) return Fail(result.status());
  if (absl::GetFlag(FLAGS_json)) {
    PrintJson({{"frame", put.name},
               {"revision", result->revision},
               {"commit_time", FormatTime(result->commit_time_ns)}});
  } else {
    std::printf("put %s (%s, parent %s): revision %lld\n", put.name.c_str(),
                KindName(put.kind).c_str(), put.parent.empty() ? "none" : put.parent.c_str(),
                static_cast<long long>(result->revision));
  }
  return client::kExitOk;
}

int Load(const std::vector<std::string>& args) {
  if (args.size() != 1) return Usage("load FILE.yaml|FILE.json|-");
  absl::StatusOr<WriteBatch> batch = LoadTreeFile(args[0]);
  if (!batch.ok()) return Fail(batch.status());
  if (batch->ops.empty()) return Fail(absl::InvalidArgumentError("the file lists no frame"));
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<WriteResult> result = (*client)->PutFrames(*batch);
  if (!result.ok()) return Fail(result.status());
  if (absl::GetFlag(FLAGS_json)) {
    PrintJson({{"frames", batch->ops.size()}, {"revision", result->revision}});
  } else {
    std::printf("loaded %zu frames: revision %lld\n", batch->ops.size(),
                static_cast<long long>(result->revision));
  }
  return client::kExitOk;
}

int Delete(const std::vector<std::string>& args) {
  if (args.empty()) return Usage("delete NAME... [--recursive]");
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<DeleteResult> result =
      (*client)->DeleteFrames(args, absl::GetFlag(FLAGS_recursive));
  if (!result.ok()) return Fail(result.status());
  if (absl::GetFlag(FLAGS_json)) {
    PrintJson({{"deleted", result->deleted}, {"revision", result->revision}});
  } else {
    std::printf("deleted %s: revision %lld\n", absl::StrJoin(result->deleted, ", ").c_str(),
                static_cast<long long>(result->revision));
  }
  return client::kExitOk;
}

// ------------------------------------------------------------------------------ reads

int Get(const std::vector<std::string>& args) {
  if (args.size() != 1) return Usage("get NAME [--at_revision=R]");
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<FrameAt> got = (*client)->GetFrame(args[0], absl::GetFlag(FLAGS_at_revision));
  if (!got.ok()) return Fail(got.status());
  const FrameInfo& f = got->frame;
  if (absl::GetFlag(FLAGS_json)) {
    json j = FrameJson(f);
    j["revision"] = got->revision;
    PrintJson(j);
    return client::kExitOk;
  }
  std::string out;
  absl::StrAppend(&out, "frame            ", f.name, "\n");
  absl::StrAppend(&out, "parent           ", f.parent.empty() ? "(root)" : f.parent, "\n");
  absl::StrAppend(&out, "kind             ", KindName(f.kind), "\n");
  absl::StrAppend(&out, "pose             X_", f.parent.empty() ? "root" : f.parent, "_", f.name,
                  f.kind == FrameKind::kDynamic ? " (newest sample)" : "", "\n");
  absl::StrAppend(&out, TransformText(f.X_PC, absl::GetFlag(FLAGS_matrix)));
  if (f.kind == FrameKind::kDynamic) {
    absl::StrAppend(&out, "samples          ", f.sample_count, "\n");
    if (f.oldest_stamp_ns)
      absl::StrAppend(&out, "oldest stamp     ", FormatTime(*f.oldest_stamp_ns), "\n");
    if (f.newest_stamp_ns)
      absl::StrAppend(&out, "newest stamp     ", FormatTime(*f.newest_stamp_ns), "\n");
    if (f.history) {
      absl::StrAppend(&out, "history          ", FormatDurationNs(f.history->window_ns),
                      ", at most ", f.history->max_samples, " samples\n");
    }
    absl::StrAppend(&out, "time to live     ", f.ttl_ns ? FormatDurationNs(*f.ttl_ns) : "none",
                    "\n");
  }
  absl::StrAppend(&out, "children         ", f.child_count, "\n");
  absl::StrAppend(&out, "depth            ", f.depth, "\n");
  absl::StrAppend(&out, "authority        ", f.authority.empty() ? "(none)" : f.authority, "\n");
  absl::StrAppend(&out, "modified at      revision ", f.modified_revision, "\n");
  absl::StrAppend(&out, "read at          revision ", got->revision, "\n");
  Print(out);
  return client::kExitOk;
}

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

int Lookup(const std::vector<std::string>& args) {
  if (args.size() != 2) {
    return Usage(
        "lookup TARGET SOURCE [--at=TIME | --latest_common] [--at_revision=R] [--matrix] "
        "[--path]");
  }
  absl::StatusOr<LookupTime> time = TimeFromFlags();
  if (!time.ok()) return Fail(time.status());
  LookupQuery query;
  query.target = args[0];
  query.source = args[1];
  query.time = *time;
  query.include_path = absl::GetFlag(FLAGS_path);
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<LookupResult> result = (*client)->Lookup(query, absl::GetFlag(FLAGS_at_revision));
  if (!result.ok()) return Fail(result.status());
  if (absl::GetFlag(FLAGS_json)) {
    json j = TransformJson(result->X_TS, absl::GetFlag(FLAGS_matrix));
    j["target"] = query.target;
    j["source"] = query.source;
    j["revision"] = result->revision;
    j["time"] = result->time_ns ? json(FormatTime(*result->time_ns)) : json();
    if (query.include_path) j["path"] = result->path;
    PrintJson(j);
    return client::kExitOk;
  }
  std::string out =
      absl::StrCat("X_", query.target, "_", query.source, ": p_", query.target, " = X_",
                   query.target, "_", query.source, " * p_", query.source, "\n");
  absl::StrAppend(&out, "revision         ", result->revision, "\n");
  absl::StrAppend(&out, "time             ", TimeText(result->time_ns), "\n");
  absl::StrAppend(&out, TransformText(result->X_TS, absl::GetFlag(FLAGS_matrix)));
  if (query.include_path)
    absl::StrAppend(&out, "path             ", absl::StrJoin(result->path, " -> "), "\n");
  Print(out);
  return client::kExitOk;
}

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

int Stats(const std::vector<std::string>& args) {
  if (!args.empty()) return Usage("stats");
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<ServerStats> s = (*client)->GetStats();
  if (!s.ok()) return Fail(s.status());
  if (absl::GetFlag(FLAGS_json)) {
    json methods = json::array();
    for (const MethodStats& m : s->methods) {
      methods.push_back({{"method", m.method}, {"calls", m.calls}, {"errors", m.errors}});
    }
    PrintJson({{"revision", s->revision},
               {"frames", s->frames},
               {"samples", s->samples},
               {"oldest_retained_revision", s->oldest_retained_revision},
               {"retained_revisions", s->retained_revisions},
               {"watchers", s->watchers},
               {"start_time", FormatTime(s->start_time_ns)},
               {"methods", methods}});
    return client::kExitOk;
  }
  std::string out;
  absl::StrAppend(&out, "revision                  ", s->revision, "\n");
  absl::StrAppend(&out, "frames                    ", s->frames, "\n");
  absl::StrAppend(&out, "samples                   ", s->samples, "\n");
  absl::StrAppend(&out, "oldest retained revision  ", s->oldest_retained_revision, "\n");
  absl::StrAppend(&out, "retained revisions        ", s->retained_revisions, "\n");
  absl::StrAppend(&out, "watchers                  ", s->watchers, "\n");
  absl::StrAppend(&out, "started                   ", FormatTime(s->start_time_ns), "\n");
  if (!s->methods.empty()) absl::StrAppend(&out, "method                    calls  errors\n");
  for (const MethodStats& m : s->methods) {
    absl::StrAppend(&out, absl::StrFormat("  %-22s %7d %7d\n", m.method, m.calls, m.errors));
  }
  Print(out);
  return client::kExitOk;
}

int Health(const std::vector<std::string>& args) {
  if (args.size() > 1) return Usage("health [SERVICE]");
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  absl::StatusOr<std::string> status = (*client)->Health(args.empty() ? "" : args[0]);
  if (!status.ok()) return Fail(status.status());
  const std::string server = absl::GetFlag(FLAGS_server);
  if (absl::GetFlag(FLAGS_json)) {
    PrintJson({{"server", server}, {"status", *status}});
  } else {
    std::printf("%s %s\n", server.c_str(), status->c_str());
  }
  return *status == "SERVING" ? client::kExitOk : client::kExitUnavailable;
}

// ------------------------------------------------------------------------------ watch

int Watch(const std::vector<std::string>& args) {
  if (args.size() != 0 && args.size() != 2) {
    return Usage(
        "watch [TARGET SOURCE] [--root=FRAME] [--from_revision=R] [--count=N] [--duration=D] "
        "(no frames: the tree's changes; TARGET SOURCE: X_TARGET_SOURCE on every change)");
  }
  auto client = Connect();
  if (!client.ok()) return Fail(client.status());
  const int64_t max_events = absl::GetFlag(FLAGS_count);
  const bool as_json = absl::GetFlag(FLAGS_json);
  int64_t events = 0;
  WatchOptions watch_options;
  if (absl::GetFlag(FLAGS_duration) != absl::InfiniteDuration()) {
    watch_options.call.deadline = absl::Now() + absl::GetFlag(FLAGS_duration);
  }
  // About half a minute of consecutive failed reconnections (backoff 0.1 s doubling to 2 s),
  // then exit 3: a server that stays away is an error, not something to wait for forever.
  watch_options.reconnect = RetryPolicy::Backoff(20, absl::Milliseconds(100), absl::Seconds(2));
  watch_options.on_disconnect = [](const absl::Status& status) {
    std::fprintf(stderr, "frametree: watch interrupted (%s: %s); reconnecting\n",
                 StatusCodeName(status.code()), std::string(status.message()).c_str());
  };
  std::unique_ptr<frametree::Watch> watch;
  if (args.empty()) {
    WatchTreeOptions options;
    options.root = absl::GetFlag(FLAGS_root);
    options.start_after_revision = absl::GetFlag(FLAGS_from_revision);
    options.watch = watch_options;
    watch = (*client)->WatchTree(options, [&](const TreeEvent& e) {
      if (as_json) {
        json changes = json::array();
        for (const TreeChange& c : e.changes) {
          json fj = FrameJson(c.frame);
          changes.push_back({{"kind", ChangeKindName(c.kind)}, {"frame", fj}});
        }
        PrintJson({{"revision", e.revision},
                   {"commit_time", FormatTime(e.commit_time_ns)},
                   {"authority", e.authority},
                   {"snapshot", e.snapshot},
                   {"changes", changes}});
      } else {
        std::vector<std::string> parts;
        for (const TreeChange& c : e.changes) {
          std::string part = absl::StrCat(ChangeKindName(c.kind), " ", c.frame.name);
          if (c.kind != TreeChangeKind::kDeleted && c.kind != TreeChangeKind::kExpired) {
            absl::StrAppend(&part, " (", c.frame.parent.empty() ? "root" : c.frame.parent, ": ",
                            PoseSummary(c.frame.X_PC), ")");
          }
          parts.push_back(part);
        }
        std::printf("revision %lld%s%s: %s\n", static_cast<long long>(e.revision),
                    e.snapshot ? " snapshot" : "",
                    e.authority.empty() ? "" : absl::StrCat(" by ", e.authority).c_str(),
                    parts.empty() ? "(no frames)" : absl::StrJoin(parts, "; ").c_str());
      }
      std::fflush(stdout);
      return max_events == 0 || ++events < max_events;
    });
  } else {
    absl::StatusOr<LookupTime> time = TimeFromFlags();
    if (!time.ok()) return Fail(time.status());
    if (time->mode == LookupTime::Mode::kAt) {
      return Fail(absl::InvalidArgumentError("watch follows the newest revision: no --at"));
    }
    WatchTransformOptions options;
    options.mode = time->mode;
    options.watch = watch_options;
    const std::string target = args[0];
    const std::string source = args[1];
    watch = (*client)->WatchTransform(
        target, source, options, [&, target, source](const TransformEvent& e) {
          if (as_json) {
            json j;
            if (e.value.ok()) {
              j = TransformJson(e.value->X_TS, false);
              j["time"] = e.value->time_ns ? json(FormatTime(*e.value->time_ns)) : json();
            } else {
              j["error"] = {{"code", StatusCodeName(e.value.status().code())},
                            {"message", std::string(e.value.status().message())}};
            }
            j["target"] = target;
            j["source"] = source;
            j["revision"] = e.revision;
            PrintJson(j);
          } else if (e.value.ok()) {
            const RigidTransform X = e.value->X_TS.Canonicalized();
            std::printf("revision %lld X_%s_%s t=%s q=%s\n", static_cast<long long>(e.revision),
                        target.c_str(), source.c_str(), Vec(X.translation()).c_str(),
                        Quat(X.rotation()).c_str());
          } else {
            std::printf("revision %lld X_%s_%s error %s: %s\n", static_cast<long long>(e.revision),
                        target.c_str(), source.c_str(), StatusCodeName(e.value.status().code()),
                        std::string(e.value.status().message()).c_str());
          }
          std::fflush(stdout);
          return max_events == 0 || ++events < max_events;
        });
  }
  absl::Status status = watch->Wait();
  // Running for --duration and stopping then is what was asked: success.
  if (status.code() == absl::StatusCode::kDeadlineExceeded && watch_options.call.deadline) {
    return client::kExitOk;
  }
  if (!status.ok()) return Fail(status);
  return client::kExitOk;
}

// ------------------------------------------------------------------------------ main

struct Command {
  std::string synopsis;
  std::function<int(const std::vector<std::string>&)> run;
};

const std::map<std::string, Command>& Commands() {
  static const auto* commands = new std::map<std::string, Command>{
      {"put",
       {"put NAME [--parent=P] [--translation=X,Y,Z] [--quaternion=W,X,Y,Z | --rpy=R,P,Y | "
        "--axis_angle=AX,AY,AZ,A] [--degrees] [--static] [--stamp=TIME]\n"
        "                     create or update one frame (a dynamic frame's sample unless "
        "--static; no parent: a root)",
        Put}},
      {"load",
       {"load FILE          a whole tree from YAML or JSON (docs/cli.md), atomically", Load}},
      {"delete", {"delete NAME...     [--recursive] delete frames (and subtrees)", Delete}},
      {"get", {"get NAME           one frame: pose, kind, samples, authority", Get}},
      {"tree", {"tree [ROOT]        the forest or a subtree with poses [--dot: Graphviz]", Tree}},
      {"lookup",
       {"lookup TARGET SOURCE  X_TARGET_SOURCE [--at=TIME | --latest_common] [--at_revision=R] "
        "[--matrix] [--path]",
        Lookup}},
      {"apply",
       {"apply TARGET SOURCE [X,Y,Z...]  p_TARGET = X_TARGET_SOURCE * p_SOURCE [--csv=FILE|-; "
        "stdin when no point is given]",
        Apply}},
      {"compose",
       {"compose TERM...    product of A:B lookups and pose:X,Y,Z[,W,QX,QY,QZ] terms (^-1: "
        "inverse)",
        Compose}},
      {"watch",
       {"watch [TARGET SOURCE]  one line per tree change, or per change of X_TARGET_SOURCE "
        "[--count=N] [--duration=D]",
        Watch}},
      {"health", {"health [SERVICE]   exit 0 if the server is SERVING (grpc.health.v1)", Health}},
      {"stats", {"stats              the server's counters", Stats}},
  };
  return *commands;
}

std::string UsageText() {
  std::string usage =
      "inspect and edit the frames of a frametree server.\n"
      "Usage: frametree [--server=ADDR] [--timeout=5s] [--json] COMMAND [ARGS...]\n"
      "Times: now, RFC 3339 (2026-01-01T00:00:00.5Z) or seconds since the epoch. Flags may be "
      "spelled with - or _ (--at-revision = --at_revision).\n"
      "Commands:\n";
  for (const auto& [name, command] : Commands()) {
    absl::StrAppend(&usage, "  ", command.synopsis, "\n");
  }
  absl::StrAppend(&usage,
                  "Exit codes: 0 ok, 1 other error, 2 usage, 3 unavailable/deadline, 4 not found, "
                  "5 invalid argument, 6 failed precondition/out of range/aborted, "
                  "7 unauthenticated/permission denied, 8 resource exhausted.");
  return usage;
}

bool LooksNumeric(const std::string& arg) {
  return arg.size() >= 2 && arg[0] == '-' && (absl::ascii_isdigit(arg[1]) || arg[1] == '.');
}

// Rewrites argv for absl: "--at-revision" -> "--at_revision"; "--flag VALUE" joined; every
// positional argument (negative numbers such as -1,2,3 included) moved after "--", in order.
std::vector<std::string> NormaliseArgs(int argc, char** argv) {
  std::vector<std::string> flags = {argv[0]};
  std::vector<std::string> positional;
  bool rest_positional = false;
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    if (rest_positional || arg == "-" || arg.empty() || arg[0] != '-' || LooksNumeric(arg)) {
      positional.push_back(arg);
      continue;
    }
    if (arg == "--") {
      rest_positional = true;
      continue;
    }
    const size_t dashes = arg.rfind("--", 0) == 0 ? 2 : 1;
    const size_t eq = arg.find('=');
    std::string name =
        arg.substr(dashes, eq == std::string::npos ? std::string::npos : eq - dashes);
    for (char& c : name) {
      if (c == '-') c = '_';
    }
    std::string value = eq == std::string::npos ? "" : arg.substr(eq);
    if (eq == std::string::npos && i + 1 < argc) {
      const absl::CommandLineFlag* flag = absl::FindCommandLineFlag(name);
      if (flag != nullptr && !flag->IsOfType<bool>()) value = absl::StrCat("=", argv[++i]);
    }
    flags.push_back(absl::StrCat("--", name, value));
  }
  flags.push_back("--");
  flags.insert(flags.end(), positional.begin(), positional.end());
  return flags;
}

}  // namespace
}  // namespace frametree::cli

int main(int argc, char** argv) {
  namespace cli = frametree::cli;
  // --help lists this program's own flags (abseil's default filter matches on the binary name).
  absl::FlagsUsageConfig usage_config;
  usage_config.contains_help_flags = [](absl::string_view file) {
    return !absl::StrContains(file, "absl/");
  };
  usage_config.contains_helpshort_flags = usage_config.contains_help_flags;
  absl::SetFlagsUsageConfig(usage_config);
  absl::SetProgramUsageMessage(cli::UsageText());
  std::vector<std::string> normalised = cli::NormaliseArgs(argc, argv);
  std::vector<char*> normalised_argv;
  for (std::string& arg : normalised) normalised_argv.push_back(arg.data());
  std::vector<char*> positional =
      absl::ParseCommandLine(static_cast<int>(normalised_argv.size()), normalised_argv.data());
  if (positional.size() < 2) {
    std::fprintf(stderr, "%s\n", cli::UsageText().c_str());
    return frametree::client::kExitUsage;
  }
  auto it = cli::Commands().find(positional[1]);
  if (it == cli::Commands().end()) {
    std::fprintf(stderr, "frametree: unknown command '%s'\n%s\n", positional[1],
                 cli::UsageText().c_str());
    return frametree::client::kExitUsage;
  }
  return it->second.run(std::vector<std::string>(positional.begin() + 2, positional.end()));
}
