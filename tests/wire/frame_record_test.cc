#include "wire/frame_record.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "wire/time.h"
#include "wire/transform.h"

namespace frametree::wire {
namespace {

FrameRecord Dynamic() {
  FrameRecord record;
  record.name = "arm";
  record.parent = "world";
  record.kind = FrameKind::kDynamic;
  record.samples = {Sample{1'000, RigidTransform::FromTranslation(Vector3(1, 0, 0))},
                    Sample{2'000, RigidTransform::FromTranslation(Vector3(2, 0, 0))}};
  record.ttl_ns = 4'000'000'000;
  record.history = HistoryLimits{10'000'000'000, 100};
  record.authority = "driver";
  record.modified_revision = 5;
  record.depth = 1;
  record.child_count = 2;
  return record;
}

TEST(WireFrameRecord, KindRoundTrips) {
  for (FrameKind kind : {FrameKind::kStatic, FrameKind::kDynamic}) {
    EXPECT_EQ(FrameKindFromProto(ToProto(kind)), kind);
  }
  EXPECT_EQ(FrameKindFromProto(v1::FRAME_KIND_UNSPECIFIED), FrameKind::kStatic);
}

TEST(WireFrameRecord, DynamicFrameCarriesItsHistory) {
  v1::Frame frame;
  ToProto(Dynamic(), &frame);
  EXPECT_EQ(frame.name(), "arm");
  EXPECT_EQ(frame.parent(), "world");
  EXPECT_EQ(frame.kind(), v1::FRAME_KIND_DYNAMIC);
  EXPECT_NEAR(frame.pose().translation().x(), 2, 1e-15);  // the newest sample
  EXPECT_EQ(FromTimestamp(frame.oldest_stamp()), 1'000);
  EXPECT_EQ(FromTimestamp(frame.newest_stamp()), 2'000);
  EXPECT_EQ(frame.sample_count(), 2);
  EXPECT_EQ(FromDuration(frame.time_to_live()), 4'000'000'000);
  EXPECT_EQ(FromDuration(frame.history_window()), 10'000'000'000);
  EXPECT_EQ(frame.max_samples(), 100);
  EXPECT_EQ(frame.authority(), "driver");
  EXPECT_EQ(frame.modified_revision(), 5);
  EXPECT_EQ(frame.depth(), 1);
  EXPECT_EQ(frame.child_count(), 2);
}

TEST(WireFrameRecord, StaticFrameHasNoHistoryFields) {
  FrameRecord record = Dynamic();
  record.kind = FrameKind::kStatic;
  record.samples.resize(1);
  v1::Frame frame;
  ToProto(record, &frame);
  EXPECT_EQ(frame.kind(), v1::FRAME_KIND_STATIC);
  EXPECT_TRUE(frame.has_pose());
  EXPECT_FALSE(frame.has_newest_stamp());
  EXPECT_FALSE(frame.has_time_to_live());
  EXPECT_FALSE(frame.has_history_window());
  EXPECT_EQ(frame.sample_count(), 0);
}

TEST(WireFrameRecord, SortParentsFirstKeepsNameOrderWithinADepth) {
  std::vector<FrameRecord> frames(4);
  const std::vector<std::pair<std::string, int>> in = {{"a", 2}, {"b", 0}, {"c", 1}, {"d", 0}};
  for (size_t i = 0; i < in.size(); ++i) {
    frames[i].name = in[i].first;
    frames[i].depth = in[i].second;
  }
  SortParentsFirst(frames);
  std::vector<std::string> names;
  for (const FrameRecord& f : frames) names.push_back(f.name);
  EXPECT_EQ(names, (std::vector<std::string>{"b", "d", "c", "a"}));
}

TEST(WireFrameRecord, ChangeEventWithoutSnapshotNamesTheFramesAndCarriesTheSamples) {
  ChangeEvent event;
  event.revision = 3;
  event.commit_time_ns = 1'700'000'000'000'000'000;
  event.authority = "driver";
  PutFrame put;
  put.name = "arm";
  put.parent = "world";
  put.kind = FrameKind::kDynamic;
  // Stored with w < 0: sent canonical.
  put.poses.push_back(PoseInput{
      7, RigidTransform::FromRotationTranslation(Quaternion(-1, 0, 0, 0), Vector3(0, 3, 0))});
  event.batch.ops.push_back(put);
  event.changes.push_back(FrameChange{"arm", ChangeKind::kCreated, "world"});
  event.changes.push_back(FrameChange{"gone", ChangeKind::kDeleted, "world"});
  v1::WatchTreeEvent out;
  ToProto(event, nullptr, &out);
  EXPECT_EQ(out.revision(), 3);
  EXPECT_EQ(FromTimestamp(out.commit_time()), event.commit_time_ns);
  EXPECT_EQ(out.authority(), "driver");
  ASSERT_EQ(out.changes_size(), 2);
  EXPECT_EQ(out.changes(0).kind(), v1::FrameChange::KIND_CREATED);
  EXPECT_EQ(out.changes(0).frame().name(), "arm");
  EXPECT_EQ(out.changes(0).frame().parent(), "world");
  ASSERT_EQ(out.changes(0).samples_size(), 1);
  EXPECT_EQ(FromTimestamp(out.changes(0).samples(0).stamp()), 7);
  const v1::RotationTranslation& rt = out.changes(0).samples(0).pose().rotation_translation();
  EXPECT_EQ(rt.rotation().w(), 1);
  EXPECT_NEAR(rt.translation().y(), 3, 1e-15);
  EXPECT_EQ(out.changes(1).kind(), v1::FrameChange::KIND_DELETED);
  EXPECT_EQ(out.changes(1).samples_size(), 0);
}

}  // namespace
}  // namespace frametree::wire
