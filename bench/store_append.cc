// A driver for instruction counts of the SQLite store's Append (callgrind), shaped like
// frametree-load's durable "4 writers x 100 frames" case: each writer re-sends the same 100
// dynamic frames under "world" with a new unstamped sample, and a store transaction (group)
// takes one batch of each writer in turn. No gRPC: the tree stages each batch and the store
// makes the group durable, as the server's committer does.
//
//   store_append PATH [GROUPS=256] [WRITERS=4] [FRAMES=100] [BATCHES_PER_GROUP=4] [FOLD_EVERY]
//
// FOLD_EVERY: SqliteStoreOptions::fold_every_groups (default: the store's default; 1 writes
// every group into `frames` directly, without log rows). At the end it prints the log's
// rows and bytes before the store is closed.
//
// Instructions per Append call, Append alone:
//   valgrind --tool=callgrind --toggle-collect='frametree::store::SqliteStore::Append*'
//     build-bench/bench/store_append /tmp/x.db
// then divide by GROUPS (per group) or GROUPS x BATCHES_PER_GROUP (per batch of FRAMES).
// The groups are preceded by one group that creates the frames (counted too: negligible
// against GROUPS of them).
#include <sqlite3.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "frametree/core/frame_tree.h"
#include "store/sqlite_store.h"

namespace {

using frametree::FrameKind;
using frametree::FrameTree;
using frametree::PoseInput;
using frametree::PutFrame;
using frametree::Quaternion;
using frametree::RigidTransform;
using frametree::Snapshot;
using frametree::Vector3;
using frametree::WriteBatch;

WriteBatch WriterBatch(int writer, int frames) {
  WriteBatch batch;
  for (int i = 0; i < frames; ++i) {
    PutFrame put;
    put.name = absl::StrCat("dur_b_w", writer, "_f", i);
    put.parent = "world";
    put.kind = FrameKind::kDynamic;
    const double half = 0.05 + 1e-6 * i;
    put.poses.push_back(PoseInput{
        std::nullopt, RigidTransform::FromRotationTranslation(
                          Quaternion(std::cos(half), 0, 0, std::sin(half)), Vector3(i, 0.1, 0.2))});
    batch.ops.push_back(std::move(put));
  }
  return batch;
}

int Fail(const std::string& what) {
  std::fprintf(stderr, "store_append: %s\n", what.c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    return Fail("usage: store_append PATH [GROUPS] [WRITERS] [FRAMES] [BATCHES_PER_GROUP]");
  }
  const std::string path = argv[1];
  const int groups = argc > 2 ? std::atoi(argv[2]) : 256;
  const int writers = argc > 3 ? std::atoi(argv[3]) : 4;
  const int frames = argc > 4 ? std::atoi(argv[4]) : 100;
  const int per_group = argc > 5 ? std::atoi(argv[5]) : 4;
  frametree::store::SqliteStoreOptions options;
  if (argc > 6) options.fold_every_groups = std::atoi(argv[6]);
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((path + suffix).c_str());
  auto store = frametree::store::SqliteStore::Open(path, options);
  if (!store.ok()) return Fail(std::string(store.status().message()));
  if (auto state = (*store)->Load(); !state.ok()) {
    return Fail(std::string(state.status().message()));
  }
  FrameTree tree;
  {
    WriteBatch world;
    PutFrame root;
    root.name = "world";
    root.poses.push_back(PoseInput{});
    world.ops.push_back(std::move(root));
    std::vector<std::shared_ptr<const Snapshot>> group;
    if (!tree.Stage(std::move(world)).ok()) return Fail("staging world");
    group.push_back(tree.staged_snapshot());
    for (int w = 0; w < writers; ++w) {
      if (!tree.Stage(WriterBatch(w, frames)).ok()) return Fail("staging");
      group.push_back(tree.staged_snapshot());
    }
    if (auto s = (*store)->Append(group); !s.ok()) return Fail(std::string(s.message()));
    tree.PublishStaged();
  }
  int writer = 0;
  for (int g = 0; g < groups; ++g) {
    std::vector<std::shared_ptr<const Snapshot>> group;
    for (int b = 0; b < per_group; ++b) {
      if (!tree.Stage(WriterBatch(writer, frames)).ok()) return Fail("staging");
      writer = (writer + 1) % writers;
      group.push_back(tree.staged_snapshot());
    }
    if (auto s = (*store)->Append(group); !s.ok()) return Fail(std::string(s.message()));
    tree.PublishStaged();
  }
  std::printf("%d groups of %d batches of %d frames: revision %lld\n", groups, per_group, frames,
              static_cast<long long>(tree.revision()));
  sqlite3* db = nullptr;
  sqlite3_stmt* stmt = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK &&
      sqlite3_prepare_v2(db, "SELECT COUNT(*), TOTAL(LENGTH(images)) FROM log", -1, &stmt,
                         nullptr) == SQLITE_OK &&
      sqlite3_step(stmt) == SQLITE_ROW) {
    std::printf("log before close: %lld rows, %.0f bytes of images\n",
                static_cast<long long>(sqlite3_column_int64(stmt, 0)),
                sqlite3_column_double(stmt, 1));
  }
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  store->reset();
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((path + suffix).c_str());
  return 0;
}
