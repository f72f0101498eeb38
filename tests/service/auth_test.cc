// The auth file's parser and the principal rules (server/auth.h), without a server.
#include "server/auth.h"

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"

namespace frametree::server {
namespace {

const std::string kHashA = Sha256Hex("token-a");
const std::string kHashB = Sha256Hex("token-b");

TEST(Sha256Test, KnownVectors) {
  // FIPS 180-2 test vectors.
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256("abc").size(), 32u);
}

TEST(AuthPolicyTest, ParsesTokensIdentitiesRolesAndPrefixes) {
  const std::string text = absl::StrCat(                                                    //
      "# a comment line\n",                                                                 //
      "\n",                                                                                 //
      "sha256:", kHashA, " planner read\n",                                                 //
      "sha256:", absl::AsciiStrToUpper(kHashB), "\trobot1 write robot1/ shared/  # two\n",  //
      "x509:robot2.example robot2 admin robot2/\r\n");
  absl::StatusOr<AuthPolicy> policy = AuthPolicy::Parse(text, "auth.txt");
  ASSERT_TRUE(policy.ok()) << policy.status();
  ASSERT_EQ(policy->tokens.size(), 2u);
  ASSERT_EQ(policy->identities.size(), 1u);
  const Principal& planner = policy->tokens.at(Sha256("token-a"));
  EXPECT_EQ(planner.name, "planner");
  EXPECT_EQ(planner.role, Role::kRead);
  EXPECT_TRUE(planner.prefixes.empty());
  const Principal& robot1 = policy->tokens.at(Sha256("token-b"));
  EXPECT_EQ(robot1.role, Role::kWrite);
  EXPECT_EQ(robot1.prefixes, (std::vector<std::string>{"robot1/", "shared/"}));
  const Principal& robot2 = policy->identities.at("robot2.example");
  EXPECT_EQ(robot2.role, Role::kAdmin);
  EXPECT_EQ(robot2.prefixes, (std::vector<std::string>{"robot2/"}));
}

TEST(AuthPolicyTest, ErrorsNameTheFileAndLine) {
  struct Case {
    std::string text;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"sha256:" + kHashA + " a", "auth.txt:1: expected '<credential> <name> <role>"},
      {"\nsha256:" + kHashA + " a root",
       "auth.txt:2: role 'root' is not one of read, write, admin"},
      {"sha256:abc a read", "auth.txt:1: a token is given as sha256:<64 hex digits>"},
      {"sha256:" + std::string(64, 'g') + " a read", "sha256:<64 hex digits>"},
      {"token-a a read", "auth.txt:1: a credential starts with sha256:"},
      {"x509: a read", "x509: needs a certificate CN or SAN"},
      {"sha256:" + kHashA + " a read\nsha256:" + kHashB + " a write",
       "auth.txt:2: name 'a' is already used on line 1"},
      {"sha256:" + kHashA + " a read\nsha256:" + kHashA + " b write",
       "auth.txt:2: this token hash is already listed"},
      {"x509:host a read\nx509:host b read", "identity 'host' is already listed"},
  };
  for (const Case& c : cases) {
    absl::StatusOr<AuthPolicy> policy = AuthPolicy::Parse(c.text, "auth.txt");
    ASSERT_FALSE(policy.ok()) << c.text;
    EXPECT_EQ(policy.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(policy.status().message().find(c.message), std::string::npos)
        << policy.status().message() << " lacks " << c.message;
  }
}

TEST(AuthPolicyTest, MissingFileIsNotFound) {
  absl::StatusOr<AuthPolicy> policy = AuthPolicy::Load("/nonexistent/frametree-auth");
  ASSERT_FALSE(policy.ok());
  EXPECT_EQ(policy.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(policy.status().message().find("/nonexistent/frametree-auth"), std::string::npos);
}

TEST(CallerTest, RolesAreCumulativeAndPrefixesLimitFrames) {
  auto writer = std::make_shared<Principal>(Principal{"robot1", Role::kWrite, {"robot1/"}});
  const Caller limited(writer, /*read_outside_prefix=*/false);
  EXPECT_TRUE(limited.authenticated());
  EXPECT_EQ(limited.name(), "robot1");
  EXPECT_TRUE(limited.Require(Role::kRead, "Lookup").ok());
  EXPECT_TRUE(limited.Require(Role::kWrite, "PutFrames").ok());
  absl::Status admin = limited.Require(Role::kAdmin, "GetStats");
  EXPECT_EQ(admin.code(), absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(admin.message(), "GetStats needs role admin; 'robot1' has role write");

  EXPECT_TRUE(limited.MayWrite("robot1/arm"));
  EXPECT_FALSE(limited.MayWrite("robot1"));  // the prefix is a string prefix: "robot1/"
  EXPECT_FALSE(limited.MayWrite("robot10/arm"));
  EXPECT_FALSE(limited.MayRead("world"));
  absl::Status read = limited.CheckRead("world", "target_frame");
  EXPECT_EQ(read.code(), absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(read.message(),
            "target_frame: 'robot1' (role write, frames robot1/) may not read frame 'world'");

  const Caller reads_all(writer, /*read_outside_prefix=*/true);
  EXPECT_TRUE(reads_all.MayRead("world"));
  EXPECT_FALSE(reads_all.MayWrite("world"));

  const Caller open;  // a server without an auth file
  EXPECT_FALSE(open.authenticated());
  EXPECT_TRUE(open.Require(Role::kAdmin, "GetStats").ok());
  EXPECT_TRUE(open.MayWrite("anything"));
}

}  // namespace
}  // namespace frametree::server
