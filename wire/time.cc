#include "wire/time.h"

#include <cstdint>

#include "absl/strings/str_cat.h"
#include "wire/error_detail.h"

namespace frametree::wire {
namespace {

constexpr int64_t kNanosPerSecond = 1'000'000'000;

}  // namespace

absl::StatusOr<TimeNs> FromProto(const google::protobuf::Timestamp& t, absl::string_view field) {
  if (t.nanos() < 0 || t.nanos() >= kNanosPerSecond) {
    return InvalidField(field, "",
                        absl::StrCat("nanos must be within [0, 999999999], got ", t.nanos()));
  }
  int64_t ns = 0;
  if (__builtin_mul_overflow(t.seconds(), kNanosPerSecond, &ns) ||
      __builtin_add_overflow(ns, static_cast<int64_t>(t.nanos()), &ns)) {
    return InvalidField(field, "",
                        absl::StrCat("seconds ", t.seconds(),
                                     " is outside the range of int64 nanoseconds "
                                     "(1677-09-21 to 2262-04-11)"));
  }
  return ns;
}

google::protobuf::Timestamp ToTimestamp(TimeNs t) {
  google::protobuf::Timestamp out;
  int64_t seconds = t / kNanosPerSecond;
  int64_t nanos = t % kNanosPerSecond;
  if (nanos < 0) {
    nanos += kNanosPerSecond;
    seconds -= 1;
  }
  out.set_seconds(seconds);
  out.set_nanos(static_cast<int32_t>(nanos));
  return out;
}

TimeNs FromTimestamp(const google::protobuf::Timestamp& t) {
  return t.seconds() * kNanosPerSecond + t.nanos();
}

absl::StatusOr<TimeNs> FromProto(const google::protobuf::Duration& d, absl::string_view field) {
  if (d.seconds() < 0 || d.nanos() < 0) {
    return InvalidField(field, "", "must not be negative");
  }
  if (d.nanos() >= kNanosPerSecond) {
    return InvalidField(field, "",
                        absl::StrCat("nanos must be within [0, 999999999], got ", d.nanos()));
  }
  int64_t ns = 0;
  if (__builtin_mul_overflow(d.seconds(), kNanosPerSecond, &ns) ||
      __builtin_add_overflow(ns, static_cast<int64_t>(d.nanos()), &ns)) {
    return InvalidField(field, "", "is longer than int64 nanoseconds can hold (292 years)");
  }
  return ns;
}

google::protobuf::Duration ToDuration(TimeNs d) {
  google::protobuf::Duration out;
  out.set_seconds(d / kNanosPerSecond);
  out.set_nanos(static_cast<int32_t>(d % kNanosPerSecond));
  return out;
}

TimeNs FromDuration(const google::protobuf::Duration& d) {
  return d.seconds() * kNanosPerSecond + d.nanos();
}

}  // namespace frametree::wire
