#include "store/frame_record_codec.h"

#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"

namespace frametree::store {
namespace {

constexpr uint8_t kHasTtl = 1;
constexpr uint8_t kHasSample = 2;

absl::Status Truncated(absl::string_view of, const ByteReader& in) {
  return absl::DataLossError(absl::StrCat("truncated in ", of, " (", in.size(), " bytes in all)"));
}

// Reads a sample (i64 stamp_ns · f64 × 8, the pose's dual quaternion) into `r`.
absl::Status DecodeSample(ByteReader& in, absl::string_view of, FrameRecord* r) {
  int64_t stamp = 0;
  double d[8];
  if (!in.I64(&stamp)) return Truncated(of, in);
  for (double& x : d) {
    if (!in.F64(&x)) return Truncated(of, in);
  }
  absl::StatusOr<RigidTransform> X = RigidTransform::FromStoredDualQuaternion(
      DualQuaternion(Quaternion(d[0], d[1], d[2], d[3]), Quaternion(d[4], d[5], d[6], d[7])));
  if (!X.ok()) {
    return absl::DataLossError(
        absl::StrCat("the pose of ", of, " is not a rigid transform: ", X.status().message()));
  }
  r->samples.push_back(Sample{stamp, *X});
  return absl::OkStatus();
}

bool DecodeStr64(ByteReader& in, std::string* s) {
  int64_t n = 0;
  return in.I64(&n) && n >= 0 && in.Bytes(static_cast<size_t>(n), s);
}

absl::StatusOr<FrameRecord> DecodeLayout2(ByteReader& in, FrameRecord r, absl::string_view of) {
  uint8_t kind = 0, flags = 0;
  uint32_t max_samples = 0;
  if (!DecodeStr32(in, &r.parent) || !in.U8(&kind) || !in.U8(&flags)) return Truncated(of, in);
  if (kind > 1) return absl::DataLossError(absl::StrCat(of, " has unknown kind ", kind));
  if ((flags & ~(kHasTtl | kHasSample)) != 0) {
    return absl::DataLossError(absl::StrCat(of, " has unknown flags ", flags));
  }
  r.kind = kind == 0 ? FrameKind::kStatic : FrameKind::kDynamic;
  if (flags & kHasTtl) {
    int64_t ttl = 0;
    if (!in.I64(&ttl)) return Truncated(of, in);
    r.ttl_ns = ttl;
  }
  if (!in.I64(&r.history.window_ns) || !in.U32(&max_samples)) return Truncated(of, in);
  r.history.max_samples = static_cast<int32_t>(max_samples);
  if (!DecodeStr32(in, &r.authority) || !in.I64(&r.modified_revision) ||
      !in.I64(&r.last_arrival_ns)) {
    return Truncated(of, in);
  }
  if (flags & kHasSample) {
    if (absl::Status st = DecodeSample(in, of, &r); !st.ok()) return st;
  }
  return r;
}

absl::StatusOr<FrameRecord> DecodeLayout1(ByteReader& in, FrameRecord r, absl::string_view of) {
  uint8_t kind = 0, has_ttl = 0, has_sample = 0;
  int64_t max_samples = 0;
  if (!DecodeStr64(in, &r.parent) || !in.U8(&kind) || !in.U8(&has_ttl)) return Truncated(of, in);
  if (kind > 1) return absl::DataLossError(absl::StrCat(of, " has unknown kind ", kind));
  r.kind = kind == 0 ? FrameKind::kStatic : FrameKind::kDynamic;
  if (has_ttl != 0) {
    int64_t ttl = 0;
    if (!in.I64(&ttl)) return Truncated(of, in);
    r.ttl_ns = ttl;
  }
  if (!in.I64(&r.history.window_ns) || !in.I64(&max_samples)) return Truncated(of, in);
  if (max_samples > std::numeric_limits<int32_t>::max() ||
      max_samples < std::numeric_limits<int32_t>::min()) {
    return absl::DataLossError(
        absl::StrCat(of, " has history max_samples ", max_samples, " out of range"));
  }
  r.history.max_samples = static_cast<int32_t>(max_samples);
  if (!DecodeStr64(in, &r.authority) || !in.I64(&r.last_arrival_ns) || !in.U8(&has_sample)) {
    return Truncated(of, in);
  }
  if (has_sample != 0) {
    if (absl::Status st = DecodeSample(in, of, &r); !st.ok()) return st;
  }
  return r;
}

}  // namespace

void EncodeFrameRecord(const FrameRecord& r, const std::optional<Sample>& newest, ByteWriter& out) {
  EncodeStr32(r.parent, out);
  out.U8(r.kind == FrameKind::kStatic ? 0 : 1);
  out.U8((r.ttl_ns ? kHasTtl : 0) | (newest ? kHasSample : 0));
  if (r.ttl_ns) out.I64(*r.ttl_ns);
  out.I64(r.history.window_ns);
  out.U32(static_cast<uint32_t>(r.history.max_samples));
  EncodeStr32(r.authority, out);
  out.I64(r.modified_revision);
  out.I64(r.last_arrival_ns);
  if (newest) {
    out.I64(newest->stamp_ns);
    const DualQuaternion& q = newest->X_PC.dual_quaternion();
    for (double v : {q.real().w(), q.real().x(), q.real().y(), q.real().z(), q.dual().w(),
                     q.dual().x(), q.dual().y(), q.dual().z()}) {
      out.F64(v);
    }
  }
}

absl::StatusOr<FrameRecord> DecodeFrameRecord(ByteReader& in, uint8_t layout, std::string name,
                                              absl::string_view of) {
  FrameRecord r;
  r.name = std::move(name);
  absl::StatusOr<FrameRecord> decoded;
  switch (layout) {
    case 1:
      decoded = DecodeLayout1(in, std::move(r), of);
      break;
    case kFrameRecordLayout:
      decoded = DecodeLayout2(in, std::move(r), of);
      break;
    default:
      return absl::DataLossError(absl::StrCat(of, " has unknown record layout ", layout,
                                              " (this server reads layouts 1 and ",
                                              kFrameRecordLayout, ")"));
  }
  if (!decoded.ok()) return decoded;
  if (absl::Status s = CheckStoredFrame(*decoded, of); !s.ok()) return s;
  return decoded;
}

absl::Status CheckStoredFrame(const FrameRecord& r, absl::string_view of) {
  if (r.ttl_ns && *r.ttl_ns < 0) {
    return absl::DataLossError(absl::StrCat(of, " has a negative ttl_ns ", *r.ttl_ns));
  }
  if (r.history.window_ns < 0) {
    return absl::DataLossError(
        absl::StrCat(of, " has a negative history window_ns ", r.history.window_ns));
  }
  if (r.history.max_samples < 0) {
    return absl::DataLossError(
        absl::StrCat(of, " has a negative history max_samples ", r.history.max_samples));
  }
  if (r.kind == FrameKind::kStatic && r.samples.empty()) {
    return absl::DataLossError(absl::StrCat(of, " is static and has no pose"));
  }
  return absl::OkStatus();
}

}  // namespace frametree::store
