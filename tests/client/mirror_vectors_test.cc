// The conformance vectors' `tree` and `timed_tree` cases through a mirror: each case's frames
// are written to a real server with one PutFrames, a Mirror follows it, and every query is asked
// of both (both interpolation methods for timed queries): the mirror answers exactly what the
// server answers at that revision, and that answer matches the vectors' expected values.
#include <algorithm>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "case_common.h"
#include "client/mirror.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "tests/client/mirror_test_util.h"

namespace frametree {
namespace {

using testing::ConnectTo;
using testing::ExpectSameLookup;
using testing::StartMirrorServer;

std::vector<nlohmann::json> CasesOf(const std::string& file, const std::string& kind) {
  std::ifstream in(absl::StrCat(FRAMETREE_DATA_DIR, "/", file));
  const nlohmann::json doc = nlohmann::json::parse(in);
  std::vector<nlohmann::json> out;
  for (const nlohmann::json& c : doc.at("cases")) {
    if (c.at("kind") == kind) out.push_back(c);
  }
  return out;
}

// The case's frames as one batch, parents first (the files list them so).
WriteBatch BatchOf(const nlohmann::json& frames) {
  WriteBatch batch;
  std::vector<std::string> placed;
  std::vector<const nlohmann::json*> pending;
  for (const nlohmann::json& f : frames) pending.push_back(&f);
  while (!pending.empty()) {
    std::vector<const nlohmann::json*> next;
    for (const nlohmann::json* f : pending) {
      const bool ready = f->at("parent").is_null() ||
                         std::find(placed.begin(), placed.end(),
                                   f->at("parent").get<std::string>()) != placed.end();
      if (!ready) {
        next.push_back(f);
        continue;
      }
      PutFrame put;
      put.name = f->at("name").get<std::string>();
      if (!f->at("parent").is_null()) put.parent = f->at("parent").get<std::string>();
      if (f->contains("type") && f->at("type") == "dynamic") {
        put.kind = FrameKind::kDynamic;
        for (const nlohmann::json& s : f->at("samples")) {
          put.poses.push_back(
              PoseInput{s.at("stamp_ns").get<int64_t>(), *conformance::PoseFromJson(s)});
        }
        put.history = HistoryLimits{INT64_MAX / 2, 1000};
      } else {
        put.poses.push_back(PoseInput{std::nullopt, *conformance::PoseFromJson(*f)});
      }
      batch.ops.push_back(std::move(put));
      placed.push_back(f->at("name").get<std::string>());
    }
    if (next.size() == pending.size()) break;  // an orphan: the write fails, the test says so
    pending = std::move(next);
  }
  return batch;
}

struct Followed {
  std::unique_ptr<server::Server> server;
  std::unique_ptr<Client> client;
  std::unique_ptr<Mirror> mirror;
  int64_t revision = 0;
};

Followed Follow(const nlohmann::json& test_case) {
  Followed f;
  f.server = StartMirrorServer();
  f.client = ConnectTo(f.server->port());
  absl::StatusOr<WriteResult> w = f.client->PutFrames(BatchOf(test_case.at("input").at("frames")));
  EXPECT_TRUE(w.ok()) << w.status();
  f.revision = w.ok() ? w->revision : 0;
  f.mirror = Mirror::Start(*f.client);
  EXPECT_TRUE(f.mirror->WaitForRevision(f.revision, absl::Now() + absl::Seconds(10)).ok());
  return f;
}

TEST(MirrorVectorsTest, TreeCasesAnswerAsTheServer) {
  const std::vector<nlohmann::json> cases = CasesOf("vectors_public.json", "tree");
  ASSERT_GE(cases.size(), 8u);
  for (const nlohmann::json& c : cases) {
    SCOPED_TRACE(c.at("id").get<std::string>());
    Followed f = Follow(c);
    const conformance::Tolerance tol = conformance::ToleranceFromJson(c.at("tol"));
    const nlohmann::json& queries = c.at("input").at("queries");
    const nlohmann::json& results = c.at("expected").at("results");
    ASSERT_EQ(queries.size(), results.size());
    for (size_t i = 0; i < queries.size(); ++i) {
      const LookupQuery q = LookupQuery::Of(queries[i].at("target").get<std::string>(),
                                            queries[i].at("source").get<std::string>());
      ExpectSameLookup(*f.client, *f.mirror, q, f.revision);
      absl::StatusOr<LookupResult> got = f.mirror->Lookup(q, f.revision);
      ASSERT_TRUE(got.ok()) << got.status();
      const std::optional<std::string> err =
          conformance::ComparePose(got->X_TS, results[i].at("pose"), tol);
      EXPECT_FALSE(err.has_value()) << "query " << i << ": " << *err;
    }
  }
}

TEST(MirrorVectorsTest, TimedTreeCasesAnswerAsTheServer) {
  const std::vector<nlohmann::json> cases = CasesOf("timed_public.json", "timed_tree");
  ASSERT_GE(cases.size(), 60u);
  int compared = 0, errors = 0;
  for (const nlohmann::json& c : cases) {
    SCOPED_TRACE(c.at("id").get<std::string>());
    Followed f = Follow(c);
    const conformance::Tolerance tol = conformance::ToleranceFromJson(c.at("tol"));
    const nlohmann::json& queries = c.at("input").at("queries");
    const nlohmann::json& results = c.at("expected").at("results");
    ASSERT_EQ(queries.size(), results.size());
    for (size_t i = 0; i < queries.size(); ++i) {
      const std::string mode = queries[i].at("mode").get<std::string>();
      const LookupTime time = mode == "at" ? LookupTime::At(queries[i].at("time_ns").get<int64_t>())
                              : mode == "latest" ? LookupTime::Latest()
                                                 : LookupTime::LatestCommon();
      for (Interpolation method : {Interpolation::kScLerp, Interpolation::kSlerpLerp}) {
        LookupQuery q = LookupQuery::Of(queries[i].at("target").get<std::string>(),
                                        queries[i].at("source").get<std::string>(), time);
        q.interpolation = method;
        ExpectSameLookup(*f.client, *f.mirror, q, f.revision);
        ++compared;
        absl::StatusOr<LookupResult> got = f.mirror->Lookup(q, f.revision);
        if (results[i].contains("error")) {
          EXPECT_EQ(got.status().code(), absl::StatusCode::kOutOfRange) << "query " << i;
          ++errors;
          continue;
        }
        ASSERT_TRUE(got.ok()) << "query " << i << ": " << got.status();
        const nlohmann::json& want = method == Interpolation::kScLerp
                                         ? results[i].at("pose")
                                         : results[i].at("expected_slerp_lerp");
        const std::optional<std::string> err = conformance::ComparePose(got->X_TS, want, tol);
        EXPECT_FALSE(err.has_value()) << "query " << i << ": " << *err;
      }
    }
  }
  EXPECT_GT(compared, 200);
  EXPECT_GT(errors, 0);  // out-of-range answers are compared too
}

}  // namespace
}  // namespace frametree
