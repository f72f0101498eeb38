// What the wire tests check of an error: its code, and the field and frame of its ErrorDetail.
#ifndef FRAMETREE_TESTS_WIRE_WIRE_TEST_UTIL_H_
#define FRAMETREE_TESTS_WIRE_WIRE_TEST_UTIL_H_

#include <gtest/gtest.h>

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "wire/error_detail.h"

namespace frametree::wire {

inline std::string FieldOf(const absl::Status& status) { return DetailOf(status).field(); }
inline std::string FrameOf(const absl::Status& status) { return DetailOf(status).frame(); }

// INVALID_ARGUMENT naming `field` (and `frame`, when given).
inline ::testing::AssertionResult InvalidAt(const absl::Status& status, const std::string& field,
                                            const std::string& frame = "") {
  if (status.code() != absl::StatusCode::kInvalidArgument) {
    return ::testing::AssertionFailure() << "expected INVALID_ARGUMENT, got " << status;
  }
  if (FieldOf(status) != field) {
    return ::testing::AssertionFailure()
           << "field '" << FieldOf(status) << "', expected '" << field << "': " << status;
  }
  if (!frame.empty() && FrameOf(status) != frame) {
    return ::testing::AssertionFailure()
           << "frame '" << FrameOf(status) << "', expected '" << frame << "': " << status;
  }
  return ::testing::AssertionSuccess();
}
template <typename T>
::testing::AssertionResult InvalidAt(const absl::StatusOr<T>& result, const std::string& field,
                                     const std::string& frame = "") {
  return InvalidAt(result.status(), field, frame);
}

}  // namespace frametree::wire

#endif  // FRAMETREE_TESTS_WIRE_WIRE_TEST_UTIL_H_
