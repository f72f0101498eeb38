// The one FrameRecord codec: every field round-trips (both kinds, with and without TTL and
// sample), and truncated or damaged bytes are DATA_LOSS naming the record and the reason; the
// containers around it (SQLite log images, etcd frame values) reject damage the same way.
#include "store/frame_record_codec.h"

#include <cstring>

#include "gtest/gtest.h"
#include "store/sqlite_log_images.h"

namespace frametree::store {
namespace {

FrameRecord Full() {
  FrameRecord r;
  r.name = "arm";
  r.parent = "world";
  r.kind = FrameKind::kDynamic;
  r.ttl_ns = 5'000'000'000;
  r.history = HistoryLimits{10'000'000'000, 3};
  r.authority = "robot-b";
  r.modified_revision = 41;
  r.last_arrival_ns = 1'700'000'000'000'000'123;
  return r;
}

Sample ASample() {
  return Sample{1'700'000'000'000'000'099,
                RigidTransform::FromRotationTranslation(Quaternion(0.5, 0.5, -0.5, 0.5),
                                                        Vector3(0.25, -1.5, 2))};
}

std::string Encode(const FrameRecord& r, const std::optional<Sample>& newest) {
  ByteWriter w;
  EncodeFrameRecord(r, newest, w);
  return w.Take();
}

absl::StatusOr<FrameRecord> Decode(absl::string_view bytes, const std::string& name = "arm") {
  ByteReader in(bytes);
  absl::StatusOr<FrameRecord> r = DecodeFrameRecord(in, kFrameRecordLayout, name, "the record");
  if (r.ok() && in.remaining() != 0) return absl::InternalError("bytes left over");
  return r;
}

void ExpectSameRecord(const FrameRecord& got, const FrameRecord& want,
                      const std::optional<Sample>& newest) {
  EXPECT_EQ(got.name, want.name);
  EXPECT_EQ(got.parent, want.parent);
  EXPECT_EQ(got.kind, want.kind);
  EXPECT_EQ(got.ttl_ns, want.ttl_ns);
  EXPECT_EQ(got.history.window_ns, want.history.window_ns);
  EXPECT_EQ(got.history.max_samples, want.history.max_samples);
  EXPECT_EQ(got.authority, want.authority);
  EXPECT_EQ(got.modified_revision, want.modified_revision);
  EXPECT_EQ(got.last_arrival_ns, want.last_arrival_ns);
  ASSERT_EQ(got.samples.size(), newest ? 1u : 0u);
  if (!newest) return;
  EXPECT_EQ(got.samples[0].stamp_ns, newest->stamp_ns);
  // Bit for bit: the codec stores the doubles' bit patterns.
  const DualQuaternion& a = got.samples[0].X_PC.dual_quaternion();
  const DualQuaternion& b = newest->X_PC.dual_quaternion();
  const double ga[8] = {a.real().w(), a.real().x(), a.real().y(), a.real().z(),
                        a.dual().w(), a.dual().x(), a.dual().y(), a.dual().z()};
  const double gb[8] = {b.real().w(), b.real().x(), b.real().y(), b.real().z(),
                        b.dual().w(), b.dual().x(), b.dual().y(), b.dual().z()};
  EXPECT_EQ(std::memcmp(ga, gb, sizeof(ga)), 0);
}

TEST(FrameRecordCodec, EveryFieldRoundTrips) {
  const FrameRecord full = Full();
  auto back = Decode(Encode(full, ASample()));
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectSameRecord(*back, full, ASample());

  FrameRecord bare = Full();  // no TTL, no sample, empty strings, zero limits
  bare.ttl_ns.reset();
  bare.parent = "";
  bare.authority = "";
  bare.history = HistoryLimits{0, 0};
  bare.modified_revision = 0;
  bare.last_arrival_ns = 0;
  back = Decode(Encode(bare, std::nullopt));
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectSameRecord(*back, bare, std::nullopt);

  FrameRecord fixed = Full();  // static, with its pose; a TTL of 0 is kept as 0
  fixed.kind = FrameKind::kStatic;
  fixed.ttl_ns = 0;
  Sample pose{0, ASample().X_PC};
  back = Decode(Encode(fixed, pose));
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectSameRecord(*back, fixed, pose);
}

TEST(FrameRecordCodec, EveryTruncationIsDataLossNamingTheRecord) {
  const std::string bytes = Encode(Full(), ASample());
  for (size_t n = 0; n < bytes.size(); ++n) {
    auto r = Decode(bytes.substr(0, n));
    ASSERT_EQ(r.status().code(), absl::StatusCode::kDataLoss) << "cut at " << n;
    EXPECT_NE(r.status().message().find("truncated in the record"), std::string::npos)
        << r.status();
  }
}

TEST(FrameRecordCodec, DamagedFieldsAreDataLossSayingWhy) {
  const std::string good = Encode(Full(), ASample());
  const size_t kind_at = 4 + 5;  // after parent "world"
  auto with = [&](size_t at, char byte) {
    std::string b = good;
    b[at] = byte;
    return Decode(b);
  };
  auto expect = [](const absl::StatusOr<FrameRecord>& r, const std::string& why) {
    ASSERT_EQ(r.status().code(), absl::StatusCode::kDataLoss) << r.status();
    EXPECT_NE(r.status().message().find(why), std::string::npos) << r.status();
  };
  expect(with(kind_at, 7), "the record has unknown kind 7");
  expect(with(kind_at + 1, 7), "the record has unknown flags 7");
  // The TTL's top byte makes it negative.
  expect(with(kind_at + 2 + 7, static_cast<char>(0x80)), "negative ttl_ns");
  // A static frame without its pose.
  FrameRecord fixed = Full();
  fixed.kind = FrameKind::kStatic;
  expect(Decode(Encode(fixed, std::nullopt)), "is static and has no pose");
  // A pose that is not a unit dual quaternion: the real part's w scaled up.
  std::string scaled = good;
  const size_t w_at = good.size() - 8 * 8;
  double w = 0;
  std::memcpy(&w, good.data() + w_at, 8);
  w *= 3;
  std::memcpy(scaled.data() + w_at, &w, 8);
  expect(Decode(scaled), "the pose of the record is not a rigid transform");
  ByteReader in(good);
  expect(DecodeFrameRecord(in, 9, "arm", "the record"), "unknown record layout 9");
}

TEST(SqliteLogImages, ImagesRoundTripAndDamageIsDataLoss) {
  LogImagesWriter writer(2);
  writer.Frame(Full(), ASample());
  writer.Tombstone("gone");
  const std::string blob = writer.Finish(7, 1234);
  auto images = ReadLogImages(blob, 7, 1234);
  ASSERT_TRUE(images.ok()) << images.status();
  ASSERT_EQ(images->size(), 2u);
  EXPECT_EQ((*images)[0].name, "arm");
  ASSERT_TRUE((*images)[0].frame.has_value());
  ExpectSameRecord(*(*images)[0].frame, Full(), ASample());
  EXPECT_EQ((*images)[1].name, "gone");
  EXPECT_FALSE((*images)[1].frame.has_value());
  // Under another row's revision or commit time, or with any byte changed: the checksum.
  for (auto [revision, time] : {std::pair<int64_t, int64_t>{8, 1234}, {7, 1235}}) {
    auto r = ReadLogImages(blob, revision, time);
    ASSERT_EQ(r.status().code(), absl::StatusCode::kDataLoss);
    EXPECT_NE(r.status().message().find("checksum mismatch"), std::string::npos) << r.status();
  }
  for (size_t i = 0; i < blob.size(); ++i) {
    std::string damaged = blob;
    damaged[i] = static_cast<char>(damaged[i] ^ 0x10);
    EXPECT_EQ(ReadLogImages(damaged, 7, 1234).status().code(), absl::StatusCode::kDataLoss)
        << "byte " << i;
  }
  for (size_t n = 0; n < blob.size(); ++n) {
    EXPECT_EQ(ReadLogImages(blob.substr(0, n), 7, 1234).status().code(),
              absl::StatusCode::kDataLoss)
        << "cut at " << n;
  }
}

}  // namespace
}  // namespace frametree::store
