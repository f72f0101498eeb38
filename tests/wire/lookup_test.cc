#include "wire/lookup.h"

#include <gtest/gtest.h>

#include "tests/wire/wire_test_util.h"
#include "wire/time.h"
#include "wire/transform.h"

namespace frametree::wire {
namespace {

v1::LookupRequest Request(const std::string& target, const std::string& source) {
  v1::LookupRequest request;
  request.set_target_frame(target);
  request.set_source_frame(source);
  return request;
}

TEST(WireLookup, ModeAndInterpolationRoundTrip) {
  for (LookupTime::Mode mode :
       {LookupTime::Mode::kLatest, LookupTime::Mode::kLatestCommon, LookupTime::Mode::kAt}) {
    absl::StatusOr<LookupTime::Mode> back = ModeFromProto(ToProto(mode), "mode");
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(*back, mode);
  }
  for (Interpolation i : {Interpolation::kScLerp, Interpolation::kSlerpLerp}) {
    absl::StatusOr<Interpolation> back = InterpolationFromProto(ToProto(i), "interpolation");
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(*back, i);
  }
  EXPECT_EQ(*ModeFromProto(v1::TIME_MODE_UNSPECIFIED, "mode"), LookupTime::Mode::kLatest);
  EXPECT_EQ(*InterpolationFromProto(v1::INTERPOLATION_UNSPECIFIED, "i"), Interpolation::kScLerp);
}

TEST(WireLookup, RequestParsesEveryField) {
  v1::LookupRequest request = Request("world", "camera");
  request.set_mode(v1::TIME_MODE_AT);
  *request.mutable_time() = ToTimestamp(1'700'000'000'500'000'000);
  request.set_fixed_frame("odom");
  *request.mutable_source_time() = ToTimestamp(1'700'000'000'000'000'000);
  request.set_interpolation(v1::INTERPOLATION_SLERP_LERP);
  request.set_include_path(true);
  absl::StatusOr<LookupSpec> spec = FromProto(request, "lookups[2]");
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->target, "world");
  EXPECT_EQ(spec->source, "camera");
  EXPECT_EQ(spec->time.mode, LookupTime::Mode::kAt);
  EXPECT_EQ(spec->time.time_ns, 1'700'000'000'500'000'000);
  EXPECT_EQ(spec->fixed_frame, "odom");
  EXPECT_EQ(spec->source_time.mode, LookupTime::Mode::kAt);
  EXPECT_EQ(spec->source_time.time_ns, 1'700'000'000'000'000'000);
  EXPECT_EQ(spec->options.interpolation, Interpolation::kSlerpLerp);
  EXPECT_TRUE(spec->options.want_path);
  EXPECT_EQ(spec->field, "lookups[2]");
}

TEST(WireLookup, RequestChecksNameTheirFieldUnderThePrefix) {
  EXPECT_TRUE(InvalidAt(FromProto(Request("", "camera"), "lookups[1]"), "lookups[1].target_frame"));
  EXPECT_TRUE(InvalidAt(FromProto(Request("world", ""), ""), "source_frame"));
  v1::LookupRequest bad_mode = Request("a", "b");
  bad_mode.set_mode(static_cast<v1::TimeMode>(99));
  EXPECT_TRUE(InvalidAt(FromProto(bad_mode, "lookup"), "lookup.mode"));
  v1::LookupRequest at_without_time = Request("a", "b");
  at_without_time.set_mode(v1::TIME_MODE_AT);
  EXPECT_TRUE(InvalidAt(FromProto(at_without_time, ""), "time"));
  v1::LookupRequest time_without_at = Request("a", "b");
  *time_without_at.mutable_time() = ToTimestamp(5);
  EXPECT_TRUE(InvalidAt(FromProto(time_without_at, "terms[0].lookup"), "terms[0].lookup.time"));
  v1::LookupRequest bad_time = at_without_time;
  bad_time.mutable_time()->set_nanos(-1);
  EXPECT_TRUE(InvalidAt(FromProto(bad_time, ""), "time"));
  v1::LookupRequest travel_without_source_time = at_without_time;
  *travel_without_source_time.mutable_time() = ToTimestamp(5);
  travel_without_source_time.set_fixed_frame("odom");
  EXPECT_TRUE(InvalidAt(FromProto(travel_without_source_time, ""), "fixed_frame"));
  v1::LookupRequest source_time_alone = Request("a", "b");
  *source_time_alone.mutable_source_time() = ToTimestamp(5);
  EXPECT_TRUE(InvalidAt(FromProto(source_time_alone, ""), "source_time"));
  v1::LookupRequest bad_interpolation = Request("a", "b");
  bad_interpolation.set_interpolation(static_cast<v1::Interpolation>(7));
  EXPECT_TRUE(InvalidAt(FromProto(bad_interpolation, ""), "interpolation"));
  v1::LookupRequest negative_revision = Request("a", "b");
  negative_revision.set_at_revision(-3);
  EXPECT_TRUE(InvalidAt(FromProto(negative_revision, "lookups[0]"), "lookups[0].at_revision"));
}

TEST(WireLookup, ResultRoundTrips) {
  LookupResult result;
  result.X_TS =
      RigidTransform::FromRotationTranslation(Quaternion(0.8, 0, 0.6, 0), Vector3(1, 2, 3));
  result.time_ns = 1'700'000'000'000'000'001;
  result.revision = 12;
  result.path = {"camera", "base", "world"};
  v1::LookupResponse response;
  ToProto(result, &response);
  absl::StatusOr<LookupResult> back = FromProto(response);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(back->X_TS.IsApprox(result.X_TS, 1e-12, 1e-12));
  EXPECT_EQ(back->time_ns, result.time_ns);
  EXPECT_EQ(back->revision, 12);
  EXPECT_EQ(back->path, result.path);
  // No time used (only static frames on the path): none on the wire either.
  result.time_ns.reset();
  v1::LookupResponse untimed;
  ToProto(result, &untimed);
  EXPECT_FALSE(untimed.has_time_used());
  EXPECT_FALSE(FromProto(untimed)->time_ns.has_value());
}

}  // namespace
}  // namespace frametree::wire
