#include "wire/time.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <limits>

#include "tests/wire/wire_test_util.h"

namespace frametree::wire {
namespace {

TEST(WireTime, TimestampRoundTrips) {
  for (TimeNs t :
       {TimeNs{0}, TimeNs{1}, TimeNs{1'700'000'000'123'456'789}, TimeNs{-1}, TimeNs{-1'500'000'000},
        std::numeric_limits<TimeNs>::max(), std::numeric_limits<TimeNs>::min() + 1'000'000'000}) {
    const google::protobuf::Timestamp proto = ToTimestamp(t);
    EXPECT_GE(proto.nanos(), 0) << t;
    EXPECT_LT(proto.nanos(), 1'000'000'000) << t;
    absl::StatusOr<TimeNs> back = FromProto(proto, "time");
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(*back, t);
    EXPECT_EQ(FromTimestamp(proto), t);
  }
}

TEST(WireTime, TimestampBeforeTheEpochFloorsTheSeconds) {
  const google::protobuf::Timestamp proto = ToTimestamp(-1);
  EXPECT_EQ(proto.seconds(), -1);
  EXPECT_EQ(proto.nanos(), 999'999'999);
}

TEST(WireTime, TimestampNanosOutOfRange) {
  google::protobuf::Timestamp t;
  t.set_nanos(-1);
  EXPECT_TRUE(InvalidAt(FromProto(t, "samples[0].stamp"), "samples[0].stamp"));
  t.set_nanos(1'000'000'000);
  EXPECT_TRUE(InvalidAt(FromProto(t, "samples[0].stamp"), "samples[0].stamp"));
  t.set_nanos(999'999'999);
  EXPECT_TRUE(FromProto(t, "stamp").ok());
}

TEST(WireTime, TimestampBeyondInt64Nanoseconds) {
  google::protobuf::Timestamp t;
  t.set_seconds(9'300'000'000);  // year 2264
  EXPECT_TRUE(InvalidAt(FromProto(t, "time"), "time"));
  t.set_seconds(9'223'372'036);
  t.set_nanos(854'775'808);  // one past the largest int64
  EXPECT_TRUE(InvalidAt(FromProto(t, "time"), "time"));
  t.set_nanos(854'775'807);
  EXPECT_TRUE(FromProto(t, "time").ok());
}

TEST(WireTime, DurationRoundTrips) {
  for (TimeNs d :
       {TimeNs{0}, TimeNs{1}, TimeNs{2'500'000'000}, std::numeric_limits<TimeNs>::max()}) {
    const google::protobuf::Duration proto = ToDuration(d);
    absl::StatusOr<TimeNs> back = FromProto(proto, "time_to_live");
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(*back, d);
    EXPECT_EQ(FromDuration(proto), d);
  }
}

TEST(WireTime, DurationChecks) {
  google::protobuf::Duration d;
  d.set_seconds(-1);
  EXPECT_TRUE(InvalidAt(FromProto(d, "history_window"), "history_window"));
  d.set_seconds(0);
  d.set_nanos(-5);
  EXPECT_TRUE(InvalidAt(FromProto(d, "history_window"), "history_window"));
  d.set_nanos(1'000'000'000);
  EXPECT_TRUE(InvalidAt(FromProto(d, "history_window"), "history_window"));
  d.set_nanos(0);
  d.set_seconds(std::numeric_limits<int64_t>::max() / 1'000'000'000 + 1);
  EXPECT_TRUE(InvalidAt(FromProto(d, "min_interval"), "min_interval"));
}

}  // namespace
}  // namespace frametree::wire
