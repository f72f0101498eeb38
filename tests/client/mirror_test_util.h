// What the mirror tests share: an in-process server over TCP, a client and a mirror of it, and
// the comparison of a mirror's copy with the server's tree at one revision (every frame, every
// sample, bit for bit) and of their lookups.
#ifndef FRAMETREE_TESTS_CLIENT_MIRROR_TEST_UTIL_H_
#define FRAMETREE_TESTS_CLIENT_MIRROR_TEST_UTIL_H_

#include <algorithm>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "client/client.h"
#include "client/mirror.h"
#include "gtest/gtest.h"
#include "server/server.h"

namespace frametree::testing {

#define ASSERT_OK(expr)             \
  do {                              \
    const absl::Status s_ = (expr); \
    ASSERT_TRUE(s_.ok()) << s_;     \
  } while (false)

inline std::unique_ptr<server::Server> StartMirrorServer(server::ServerOptions options = {},
                                                         int port = 0) {
  options.listen_address = absl::StrCat("127.0.0.1:", port);
  auto server = server::Server::Start(options);
  EXPECT_TRUE(server.ok()) << server.status();
  return server.ok() ? *std::move(server) : nullptr;
}

inline std::unique_ptr<Client> ConnectTo(int port, ClientOptions options = {}) {
  auto client = Client::Connect(absl::StrCat("127.0.0.1:", port), options);
  EXPECT_TRUE(client.ok()) << client.status();
  return client.ok() ? *std::move(client) : nullptr;
}

inline RigidTransform Yaw(double yaw, double x, double y, double z) {
  return RigidTransform::FromRotationTranslation(Quaternion::FromAxisAngle(Vector3::UnitZ(), yaw),
                                                 Vector3(x, y, z));
}

// The same transform, bit for bit (both are what a Client reads: canonical, normalised).
inline void ExpectSameBits(const RigidTransform& a, const RigidTransform& b,
                           const std::string& what) {
  const DualQuaternion& p = a.dual_quaternion();
  const DualQuaternion& q = b.dual_quaternion();
  EXPECT_TRUE(p.real().w() == q.real().w() && p.real().x() == q.real().x() &&
              p.real().y() == q.real().y() && p.real().z() == q.real().z() &&
              p.dual().w() == q.dual().w() && p.dual().x() == q.dual().x() &&
              p.dual().y() == q.dual().y() && p.dual().z() == q.dual().z())
      << what;
}

// The mirror's copy at `revision` holds exactly the server's frames (of `root`'s subtree).
// `brought`: frames that entered a subtree view below a re-parented frame, whose authority and
// modified_revision the copy records as of that re-parenting (README, "Mirrors").
inline void ExpectSameTree(const Snapshot& server, const Snapshot& mirror, int64_t revision,
                           const std::string& root = "",
                           const std::vector<std::string>& brought = {}) {
  absl::StatusOr<std::vector<FrameRecord>> want = server.ListFrames(root, true);
  absl::StatusOr<std::vector<FrameRecord>> got = mirror.ListFrames(root, true);
  ASSERT_TRUE(want.ok()) << want.status();
  ASSERT_TRUE(got.ok()) << got.status();
  ASSERT_EQ(got->size(), want->size()) << "frames at revision " << revision;
  for (size_t i = 0; i < want->size(); ++i) {
    const FrameRecord& w = (*want)[i];
    const FrameRecord& g = (*got)[i];
    const std::string at = absl::StrCat("frame '", w.name, "' at revision ", revision);
    ASSERT_EQ(g.name, w.name) << at;
    if (w.name != root) {
      EXPECT_EQ(g.parent, w.parent) << at;
    }
    EXPECT_EQ(g.kind, w.kind) << at;
    EXPECT_EQ(g.ttl_ns, w.ttl_ns) << at;
    EXPECT_EQ(g.history.window_ns, w.history.window_ns) << at;
    EXPECT_EQ(g.history.max_samples, w.history.max_samples) << at;
    if (std::find(brought.begin(), brought.end(), w.name) == brought.end()) {
      EXPECT_EQ(g.authority, w.authority) << at;
      EXPECT_EQ(g.modified_revision, w.modified_revision) << at;
    }
    EXPECT_EQ(g.child_count, w.child_count) << at;
    ASSERT_EQ(g.samples.size(), w.samples.size()) << at;
    for (size_t k = 0; k < w.samples.size(); ++k) {
      EXPECT_EQ(g.samples[k].stamp_ns, w.samples[k].stamp_ns) << at << ", sample " << k;
      ExpectSameBits(g.samples[k].X_PC, w.samples[k].X_PC, absl::StrCat(at, ", sample ", k));
    }
  }
}

// A lookup answered by the server (through the client) and by the mirror: the same value bit
// for bit, or the same error.
inline void ExpectSameLookup(Client& client, const Mirror& mirror, const LookupQuery& query,
                             int64_t revision) {
  absl::StatusOr<LookupResult> want = client.Lookup(query, revision);
  absl::StatusOr<LookupResult> got = mirror.Lookup(query, revision);
  const std::string what =
      absl::StrCat("X_", query.target, "_", query.source, " at revision ", revision, " (time mode ",
                   static_cast<int>(query.time.mode), ")");
  ASSERT_EQ(got.ok(), want.ok()) << what << ": server " << want.status() << ", mirror "
                                 << got.status();
  if (!want.ok()) {
    EXPECT_EQ(got.status().code(), want.status().code()) << what;
    EXPECT_EQ(got.status().message(), want.status().message()) << what;
    return;
  }
  ExpectSameBits(got->X_TS, want->X_TS, what);
  EXPECT_EQ(got->time_ns, want->time_ns) << what;
  EXPECT_EQ(got->revision, want->revision) << what;
  EXPECT_EQ(got->path, want->path) << what;
}

}  // namespace frametree::testing

#endif  // FRAMETREE_TESTS_CLIENT_MIRROR_TEST_UTIL_H_
