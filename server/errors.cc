#include "server/errors.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "google/protobuf/any.pb.h"
#include "google/rpc/status.pb.h"

namespace frametree::server {

// The numeric codes of absl and gRPC are the same (both follow google.rpc.Code).
static_assert(static_cast<int>(absl::StatusCode::kInvalidArgument) ==
              static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT));
static_assert(static_cast<int>(absl::StatusCode::kUnauthenticated) ==
              static_cast<int>(grpc::StatusCode::UNAUTHENTICATED));
static_assert(static_cast<int>(absl::StatusCode::kOutOfRange) ==
              static_cast<int>(grpc::StatusCode::OUT_OF_RANGE));
static_assert(static_cast<int>(absl::StatusCode::kDataLoss) ==
              static_cast<int>(grpc::StatusCode::DATA_LOSS));

absl::Status WithDetail(absl::Status status, const v1::ErrorDetail& detail) {
  if (status.ok()) return status;
  v1::ErrorDetail merged = detail;
  if (auto old = status.GetPayload(kErrorDetailTypeUrl)) {
    v1::ErrorDetail existing;
    if (existing.ParseFromString(std::string(*old))) merged.MergeFrom(existing);
  }
  status.SetPayload(kErrorDetailTypeUrl, absl::Cord(merged.SerializeAsString()));
  return status;
}

absl::Status InvalidField(absl::string_view field, absl::string_view frame,
                          absl::string_view reason) {
  v1::ErrorDetail detail;
  detail.set_field(std::string(field));
  detail.set_frame(std::string(frame));
  std::string message = frame.empty() ? absl::StrCat(field, ": ", reason)
                                      : absl::StrCat("frame '", frame, "': ", field, ": ", reason);
  return WithDetail(absl::InvalidArgumentError(message), detail);
}

v1::ErrorDetail DetailOf(const absl::Status& status) {
  v1::ErrorDetail detail;
  if (auto payload = status.GetPayload(kErrorDetailTypeUrl)) {
    detail.ParseFromString(std::string(*payload));
  }
  detail.set_code(static_cast<int>(status.code()));
  detail.set_message(std::string(status.message()));
  return detail;
}

grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  google::rpc::Status rpc_status;
  rpc_status.set_code(static_cast<int>(status.code()));
  rpc_status.set_message(std::string(status.message()));
  rpc_status.add_details()->PackFrom(DetailOf(status));
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()),
                      rpc_status.SerializeAsString());
}

}  // namespace frametree::server
