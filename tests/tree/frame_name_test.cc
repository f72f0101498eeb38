#include "frametree/core/frame_name.h"

#include <string>

#include "gtest/gtest.h"
#include "tree_test_util.h"

namespace frametree {
namespace {

using testing::HasCode;

TEST(FrameName, AcceptsEveryAllowedCharacter) {
  EXPECT_TRUE(ValidateFrameName("base_link").ok());
  EXPECT_TRUE(ValidateFrameName("robot1/arm.link:2-tool").ok());
  EXPECT_TRUE(ValidateFrameName("a").ok());
  EXPECT_TRUE(ValidateFrameName("trailing/").ok());
  EXPECT_TRUE(ValidateFrameName("ABCxyz0123456789_./:-").ok());
}

TEST(FrameName, LengthLimitIs256Bytes) {
  EXPECT_TRUE(ValidateFrameName(std::string(256, 'x')).ok());
  EXPECT_TRUE(HasCode(ValidateFrameName(std::string(257, 'x')), absl::StatusCode::kInvalidArgument,
                      "longer than 256 bytes"));
  EXPECT_TRUE(HasCode(ValidateFrameName(""), absl::StatusCode::kInvalidArgument, "empty"));
}

TEST(FrameName, RejectsCharactersOutsideTheSet) {
  for (const std::string bad : {"a b", "a#b", "tab\t", "caf\xc3\xa9", "a\\b", "a*", "x,y"}) {
    EXPECT_TRUE(
        HasCode(ValidateFrameName(bad), absl::StatusCode::kInvalidArgument, "[A-Za-z0-9_./:-]"))
        << bad;
  }
  // A NUL inside is a character like any other, and not allowed.
  EXPECT_TRUE(HasCode(ValidateFrameName(absl::string_view("a\0b", 3)),
                      absl::StatusCode::kInvalidArgument, "at byte 1"));
}

TEST(FrameName, RejectsLeadingSlashAndDoubleSlash) {
  EXPECT_TRUE(
      HasCode(ValidateFrameName("/map"), absl::StatusCode::kInvalidArgument, "starts with '/'"));
  EXPECT_TRUE(HasCode(ValidateFrameName("robot//arm"), absl::StatusCode::kInvalidArgument,
                      "contains '//'"));
}

TEST(FrameName, MessageNamesTheField) {
  EXPECT_TRUE(HasCode(ValidateFrameName("/x", "ops[2].parent"), absl::StatusCode::kInvalidArgument,
                      "ops[2].parent"));
}

}  // namespace
}  // namespace frametree
