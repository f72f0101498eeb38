#include "wire/error_detail.h"

#include <gtest/gtest.h>

#include <string>

#include "wire/grpc_status.h"

namespace frametree::wire {
namespace {

TEST(WireErrorDetail, InvalidFieldNamesFieldAndFrame) {
  const absl::Status s = InvalidField("operations[1].upsert.kind", "arm", "unknown value");
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), "frame 'arm': operations[1].upsert.kind: unknown value");
  const v1::ErrorDetail detail = DetailOf(s);
  EXPECT_EQ(detail.field(), "operations[1].upsert.kind");
  EXPECT_EQ(detail.frame(), "arm");
  EXPECT_EQ(detail.code(), static_cast<int>(absl::StatusCode::kInvalidArgument));
  EXPECT_EQ(detail.message(), s.message());
  EXPECT_EQ(InvalidField("terms", "", "empty").message(), "terms: empty");
}

TEST(WireErrorDetail, TooManyEntriesIsResourceExhausted) {
  const absl::Status s = TooManyEntries("lookups", 12, 10);
  EXPECT_EQ(s.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(s.message(), "lookups: 12 entries, more than the server's limit of 10");
  EXPECT_EQ(DetailOf(s).field(), "lookups");
}

TEST(WireErrorDetail, WithDetailKeepsWhatIsAlreadySet) {
  v1::ErrorDetail first;
  first.set_field("name");
  v1::ErrorDetail second;
  second.set_field("other");
  second.set_revision(7);
  const absl::Status s = WithDetail(WithDetail(absl::NotFoundError("gone"), first), second);
  EXPECT_EQ(DetailOf(s).field(), "name");
  EXPECT_EQ(DetailOf(s).revision(), 7);
  EXPECT_TRUE(WithDetail(absl::OkStatus(), first).ok());
}

TEST(WireErrorDetail, PayloadDetailIsAbsentWithoutOne) {
  EXPECT_FALSE(PayloadDetail(absl::InternalError("x")).has_value());
  absl::Status garbage = absl::InternalError("x");
  garbage.SetPayload(kErrorDetailTypeUrl, absl::Cord("\xff\xff\xff"));
  EXPECT_FALSE(PayloadDetail(garbage).has_value());
}

TEST(WireErrorDetail, StatusOfRoundTripsDetailOf) {
  const absl::Status s = InvalidField("time", "base", "required");
  const absl::Status back = StatusOf(DetailOf(s));
  EXPECT_EQ(back.code(), s.code());
  EXPECT_EQ(back.message(), s.message());
  ASSERT_TRUE(PayloadDetail(back).has_value());
  EXPECT_EQ(PayloadDetail(back)->frame(), "base");
}

TEST(WireErrorDetail, CheckFrameNameCutsTheNameToValidUtf8) {
  EXPECT_TRUE(CheckFrameName("arm", "name").ok());
  const absl::Status s = CheckFrameName("bad\xff name", "operations[0].upsert.name");
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(DetailOf(s).field(), "operations[0].upsert.name");
  EXPECT_EQ(DetailOf(s).frame(), "bad\xEF\xBF\xBD name");
}

TEST(WireErrorDetail, CheckRevision) {
  EXPECT_TRUE(CheckRevision(0, "at_revision").ok());
  const absl::Status s = CheckRevision(-1, "expected_revision");
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(DetailOf(s).field(), "expected_revision");
}

TEST(WireGrpcStatus, RoundTripsCodeMessageAndDetail) {
  v1::ErrorDetail detail;
  detail.set_edge("arm");
  detail.set_revision(42);
  const absl::Status s = WithDetail(absl::OutOfRangeError("too old"), detail);
  const grpc::Status sent = ToGrpcStatus(s);
  EXPECT_EQ(sent.error_code(), grpc::StatusCode::OUT_OF_RANGE);
  EXPECT_EQ(sent.error_message(), "too old");
  const absl::Status back = FromGrpcStatus(sent);
  EXPECT_EQ(back.code(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(back.message(), "too old");
  ASSERT_TRUE(PayloadDetail(back).has_value());
  EXPECT_EQ(PayloadDetail(back)->edge(), "arm");
  EXPECT_EQ(PayloadDetail(back)->revision(), 42);
  EXPECT_EQ(PayloadDetail(back)->code(), static_cast<int>(absl::StatusCode::kOutOfRange));
}

TEST(WireGrpcStatus, OkAndDetailLessStatuses) {
  EXPECT_TRUE(ToGrpcStatus(absl::OkStatus()).ok());
  EXPECT_TRUE(FromGrpcStatus(grpc::Status::OK).ok());
  const absl::Status plain =
      FromGrpcStatus(grpc::Status(grpc::StatusCode::UNAVAILABLE, "connection refused"));
  EXPECT_EQ(plain.code(), absl::StatusCode::kUnavailable);
  EXPECT_FALSE(PayloadDetail(plain).has_value());
  const absl::Status corrupt =
      FromGrpcStatus(grpc::Status(grpc::StatusCode::INTERNAL, "x", "\xff\xff"));
  EXPECT_EQ(corrupt.code(), absl::StatusCode::kInternal);
  EXPECT_FALSE(PayloadDetail(corrupt).has_value());
}

TEST(WireGrpcStatus, MessageIsMadeValidUtf8) {
  const grpc::Status sent = ToGrpcStatus(absl::NotFoundError("frame 'a\xff' not found"));
  EXPECT_EQ(sent.error_message(), "frame 'a\xEF\xBF\xBD' not found");
}

}  // namespace
}  // namespace frametree::wire
