// etcd values written by the previous release (tests/store/testdata/etcd_values_v1.txt, see
// the README there): frame records, a batch, an expiry and a fence decode to what was written.
#include <fstream>
#include <map>
#include <sstream>

#include "absl/strings/escaping.h"
#include "gtest/gtest.h"
#include "store/etcd_values.h"
#include "tests/store/legacy_data.h"

namespace frametree::store {
namespace {

using frametree::testing::ExpectLegacyFrame;
using frametree::testing::kLegacyT0;
using frametree::testing::LegacyDataPath;
using frametree::testing::LegacyFrames;

// "KIND NAME HEX" lines -> NAME -> bytes, per kind.
std::map<std::string, std::map<std::string, std::string>> ReadValues() {
  std::ifstream in(LegacyDataPath("etcd_values_v1.txt"));
  EXPECT_TRUE(in.good());
  std::map<std::string, std::map<std::string, std::string>> values;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream fields(line);
    std::string kind, name, hex;
    fields >> kind >> name >> hex;
    values[kind][name] = absl::HexStringToBytes(hex);
  }
  return values;
}

TEST(LegacyEtcdValues, FrameRecordsOfThePreviousReleaseDecode) {
  auto values = ReadValues();
  const auto want = LegacyFrames();
  ASSERT_EQ(values["frame"].size(), want.size() + 1);
  for (const auto& frame : want) {
    auto got = DecodeFrameValue(frame.record.name, values["frame"][frame.record.name]);
    ASSERT_TRUE(got.ok()) << got.status();
    ExpectLegacyFrame(*got, frame, /*with_modified=*/false);
  }
  auto bare = DecodeFrameValue("bare", values["frame"]["bare"]);
  ASSERT_TRUE(bare.ok()) << bare.status();
  EXPECT_EQ(bare->parent, "world");
  EXPECT_EQ(bare->kind, FrameKind::kDynamic);
  EXPECT_FALSE(bare->ttl_ns.has_value());
  EXPECT_EQ(bare->history.window_ns, 0);
  EXPECT_EQ(bare->history.max_samples, 0);
  EXPECT_EQ(bare->authority, "");
  EXPECT_EQ(bare->last_arrival_ns, 0);
  EXPECT_TRUE(bare->samples.empty());
}

TEST(LegacyEtcdValues, GuardValuesOfThePreviousReleaseDecode) {
  auto values = ReadValues();
  auto batch = DecodeGuardValue(values["batch"]["replica:7"]);
  ASSERT_TRUE(batch.ok()) << batch.status();
  EXPECT_FALSE(batch->fence);
  EXPECT_EQ(batch->write_id, "replica:7");
  EXPECT_EQ(batch->event.commit_time_ns, kLegacyT0 + 1234);
  EXPECT_EQ(batch->event.source, EventSource::kBatch);
  EXPECT_EQ(batch->event.authority, "robot-b");
  EXPECT_EQ(batch->event.batch.authority, "robot-b");
  ASSERT_EQ(batch->event.batch.ops.size(), 3u);
  const auto& put = std::get<PutFrame>(batch->event.batch.ops[0]);
  EXPECT_EQ(put.name, "arm");
  EXPECT_EQ(put.parent, "world");
  EXPECT_EQ(put.kind, FrameKind::kDynamic);
  ASSERT_EQ(put.poses.size(), 2u);
  EXPECT_FALSE(put.poses[0].stamp_ns.has_value());
  EXPECT_NEAR(put.poses[0].X_PC.translation().x, 4, 1e-12);
  EXPECT_NEAR(put.poses[0].X_PC.translation().z, 0.5, 1e-12);
  EXPECT_EQ(put.poses[1].stamp_ns, 99);
  EXPECT_NEAR(put.poses[1].X_PC.translation().y, 2, 1e-12);
  EXPECT_EQ(put.ttl_ns, 5);
  ASSERT_TRUE(put.history.has_value());
  EXPECT_EQ(put.history->window_ns, 77);
  EXPECT_EQ(put.history->max_samples, 8);
  const auto& move = std::get<MoveFrame>(batch->event.batch.ops[1]);
  EXPECT_EQ(move.name, "arm");
  EXPECT_NEAR(move.delta.translation().z, 3, 1e-12);
  EXPECT_EQ(move.side, MoveFrame::Side::kInFrame);
  EXPECT_EQ(move.stamp_ns, 42);
  const auto& del = std::get<DeleteFrame>(batch->event.batch.ops[2]);
  EXPECT_EQ(del.name, "gone");
  EXPECT_TRUE(del.recursive);

  auto expiry = DecodeGuardValue(values["expiry"]["replica:9"]);
  ASSERT_TRUE(expiry.ok()) << expiry.status();
  EXPECT_FALSE(expiry->fence);
  EXPECT_EQ(expiry->write_id, "replica:9");
  EXPECT_EQ(expiry->event.source, EventSource::kExpiry);
  EXPECT_EQ(expiry->event.commit_time_ns, kLegacyT0 + 9000);
  EXPECT_TRUE(expiry->event.batch.ops.empty());

  auto fence = DecodeGuardValue(values["fence"]["replica:8/fence"]);
  ASSERT_TRUE(fence.ok()) << fence.status();
  EXPECT_TRUE(fence->fence);
  EXPECT_EQ(fence->write_id, "replica:8/fence");
  EXPECT_EQ(fence->fence_tree_revision, 41);
  EXPECT_EQ(fence->fence_commit_time_ns, 9);
}

}  // namespace
}  // namespace frametree::store
