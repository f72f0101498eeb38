// The tree's refusal reaches a write's answer as a struct beside its status (write_path.cc):
// filled when the tree's reason stands, cleared when a store failure answers the job instead.
#include <future>
#include <string>
#include <thread>
#include <vector>

#include "frametree/core/error_detail.h"
#include "gtest/gtest.h"
#include "server/write_path.h"
#include "tests/service/write_path_test_util.h"

namespace frametree::server {
namespace {

using write_path_testing::Answers;
using write_path_testing::GateStore;
using write_path_testing::Opener;
using write_path_testing::PutStatic;
using write_path_testing::ReturnsSoon;
using write_path_testing::Spawn;

TEST(WritePathErrorDetail, ARefusalStandsWithItsDetailAndAStoreFailureClearsIt) {
  FrameTree tree;
  GateStore store;
  Answers answers(3);
  WritePath path(&tree, &store, 1000, [] {});
  store.SetOpen(false);
  std::vector<std::future<void>> submitted;
  Opener opener(&store);
  submitted.push_back(Spawn([&] { path.Submit(PutStatic("world", ""), answers.For(0)); }));
  ASSERT_TRUE(store.AwaitEntered(1));  // the leader waits in Append with the first write
  store.FailFrom(2);
  // Queued behind it, as one group: a valid write, and one the tree refuses.
  ErrorDetail failed_group;
  failed_group.frame = "left over";
  submitted.push_back(Spawn([&] {
    path.Submit(PutStatic("a", "world"), answers.For(1));
    path.Submit(PutStatic("b", "nowhere"), answers.For(2), nullptr, &failed_group);
  }));
  ASSERT_TRUE(ReturnsSoon(submitted[1]));
  store.SetOpen(true);
  ASSERT_TRUE(ReturnsSoon(submitted[0]));
  ASSERT_TRUE(answers.AwaitCount(3));
  EXPECT_EQ(answers.result(2).status().code(), absl::StatusCode::kUnavailable);
  EXPECT_FALSE(failed_group.op.has_value());
  EXPECT_TRUE(failed_group.frame.empty());
  // The store works again: the tree's refusal is answered with its detail.
  store.FailFrom(0);
  ErrorDetail refused;
  Answers again(1);
  path.Submit(PutStatic("b", "nowhere"), again.For(0), nullptr, &refused);
  path.Flush();
  ASSERT_TRUE(again.AwaitCount(1));
  EXPECT_EQ(again.result(0).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(refused.op, 0u);
  EXPECT_EQ(refused.field, ErrorDetail::Field::kParent);
  EXPECT_EQ(refused.frame, "nowhere");
}

}  // namespace
}  // namespace frametree::server
