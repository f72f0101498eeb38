#include "server/auth.h"

#include <openssl/evp.h>

#include <fstream>
#include <optional>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "server/errors.h"

namespace frametree::server {
namespace {

constexpr absl::string_view kTokenScheme = "sha256:";
constexpr absl::string_view kIdentityScheme = "x509:";

absl::StatusOr<Role> ParseRole(absl::string_view text) {
  if (text == "read") return Role::kRead;
  if (text == "write") return Role::kWrite;
  if (text == "admin") return Role::kAdmin;
  return absl::InvalidArgumentError(
      absl::StrCat("role '", text, "' is not one of read, write, admin"));
}

bool IsLowerHex(absl::string_view text) {
  for (char c : text) {
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  }
  return true;
}

// The token of an `authorization: Bearer <token>` entry, or nullopt if there is none.
// Sets *malformed if an authorization entry is present but is not a bearer token.
std::optional<std::string> BearerToken(const grpc::ServerContextBase& context, bool* malformed) {
  const auto& metadata = context.client_metadata();
  auto it = metadata.find("authorization");
  if (it == metadata.end()) return std::nullopt;
  absl::string_view value(it->second.data(), it->second.size());
  constexpr absl::string_view kBearer = "bearer ";
  if (value.size() <= kBearer.size() ||
      !absl::EqualsIgnoreCase(value.substr(0, kBearer.size()), kBearer)) {
    *malformed = true;
    return std::nullopt;
  }
  return std::string(absl::StripAsciiWhitespace(value.substr(kBearer.size())));
}

}  // namespace

absl::string_view RoleName(Role role) {
  switch (role) {
    case Role::kRead:
      return "read";
    case Role::kWrite:
      return "write";
    case Role::kAdmin:
      return "admin";
  }
  return "?";
}

bool Principal::Covers(absl::string_view frame) const {
  if (prefixes.empty()) return true;
  for (const std::string& prefix : prefixes) {
    if (absl::StartsWith(frame, prefix)) return true;
  }
  return false;
}

std::string Principal::Describe() const {
  return absl::StrCat(
      "role ", RoleName(role), ", ",
      prefixes.empty() ? "every frame" : absl::StrCat("frames ", absl::StrJoin(prefixes, " or ")));
}

std::string Sha256(absl::string_view data) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int size = 0;
  if (EVP_Digest(data.data(), data.size(), digest, &size, EVP_sha256(), nullptr) != 1) {
    return std::string();
  }
  return std::string(reinterpret_cast<const char*>(digest), size);
}

std::string Sha256Hex(absl::string_view data) { return absl::BytesToHexString(Sha256(data)); }

absl::StatusOr<AuthPolicy> AuthPolicy::Parse(absl::string_view text, absl::string_view source) {
  AuthPolicy policy;
  int line_number = 0;
  absl::flat_hash_map<std::string, int> names;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    auto fail = [&](absl::string_view why) {
      return absl::InvalidArgumentError(absl::StrCat(source, ":", line_number, ": ", why));
    };
    if (size_t hash = line.find('#'); hash != absl::string_view::npos) line = line.substr(0, hash);
    std::vector<absl::string_view> fields =
        absl::StrSplit(line, absl::ByAnyChar(" \t\r"), absl::SkipEmpty());
    if (fields.empty()) continue;
    if (fields.size() < 3) {
      return fail("expected '<credential> <name> <role> [<prefix> ...]'");
    }
    Principal principal;
    principal.name = std::string(fields[1]);
    absl::StatusOr<Role> role = ParseRole(fields[2]);
    if (!role.ok()) return fail(role.status().message());
    principal.role = *role;
    for (size_t i = 3; i < fields.size(); ++i) principal.prefixes.emplace_back(fields[i]);
    if (auto [it, fresh] = names.emplace(principal.name, line_number); !fresh) {
      return fail(absl::StrCat("name '", principal.name, "' is already used on line ", it->second,
                               " (names are recorded as authorities: keep them apart)"));
    }
    absl::string_view credential = fields[0];
    if (absl::ConsumePrefix(&credential, kTokenScheme)) {
      const std::string hex = absl::AsciiStrToLower(credential);
      if (hex.size() != 64 || !IsLowerHex(hex)) {
        return fail("a token is given as sha256:<64 hex digits> (the SHA-256 of the token)");
      }
      if (!policy.tokens.emplace(absl::HexStringToBytes(hex), std::move(principal)).second) {
        return fail("this token hash is already listed");
      }
    } else if (absl::ConsumePrefix(&credential, kIdentityScheme)) {
      if (credential.empty()) return fail("x509: needs a certificate CN or SAN");
      if (!policy.identities.emplace(std::string(credential), std::move(principal)).second) {
        return fail(absl::StrCat("identity '", credential, "' is already listed"));
      }
    } else {
      return fail("a credential starts with sha256: (a token's hash) or x509: (a certificate)");
    }
  }
  return policy;
}

absl::StatusOr<AuthPolicy> AuthPolicy::Load(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(absl::StrCat("--auth_file: cannot read '", path, "'"));
  }
  std::stringstream text;
  text << in.rdbuf();
  if (in.bad()) return absl::UnavailableError(absl::StrCat("--auth_file: error reading ", path));
  return Parse(text.str(), path);
}

const std::string& Caller::name() const {
  static const std::string* const kEmpty = new std::string();
  return principal_ != nullptr ? principal_->name : *kEmpty;
}

absl::Status Caller::Require(Role role, absl::string_view method) const {
  if (principal_ == nullptr || principal_->role >= role) return absl::OkStatus();
  return absl::PermissionDeniedError(absl::StrCat(method, " needs role ", RoleName(role), "; '",
                                                  principal_->name, "' has role ",
                                                  RoleName(principal_->role)));
}

bool Caller::MayRead(absl::string_view frame) const {
  return principal_ == nullptr || read_outside_prefix_ || principal_->Covers(frame);
}

bool Caller::MayWrite(absl::string_view frame) const {
  return principal_ == nullptr || principal_->Covers(frame);
}

absl::Status Caller::Denied(absl::string_view verb, absl::string_view frame,
                            absl::string_view field) const {
  v1::ErrorDetail detail;
  detail.set_frame(std::string(frame));
  detail.set_field(std::string(field));
  return WithDetail(absl::PermissionDeniedError(absl::StrCat(field, ": '", principal_->name, "' (",
                                                             principal_->Describe(), ") may not ",
                                                             verb, " frame '", frame, "'")),
                    detail);
}

absl::Status Caller::CheckRead(absl::string_view frame, absl::string_view field) const {
  return MayRead(frame) ? absl::OkStatus() : Denied("read", frame, field);
}

absl::Status Caller::CheckWrite(absl::string_view frame, absl::string_view field) const {
  return MayWrite(frame) ? absl::OkStatus() : Denied("write", frame, field);
}

absl::StatusOr<std::shared_ptr<Authorizer>> Authorizer::Create(AuthOptions options) {
  std::shared_ptr<Authorizer> authorizer(new Authorizer(std::move(options)));
  if (authorizer->enabled()) {
    absl::StatusOr<AuthPolicy> policy = AuthPolicy::Load(authorizer->options_.file);
    if (!policy.ok()) return policy.status();
    absl::MutexLock lock(&authorizer->mu_);
    authorizer->policy_ = std::make_shared<const AuthPolicy>(*std::move(policy));
  }
  return authorizer;
}

absl::Status Authorizer::Reload() {
  if (!enabled()) return absl::OkStatus();
  absl::StatusOr<AuthPolicy> policy = AuthPolicy::Load(options_.file);
  if (!policy.ok()) return policy.status();
  auto next = std::make_shared<const AuthPolicy>(*std::move(policy));
  absl::MutexLock lock(&mu_);
  policy_ = std::move(next);
  return absl::OkStatus();
}

std::shared_ptr<const AuthPolicy> Authorizer::policy() const {
  absl::MutexLock lock(&mu_);
  return policy_;
}

std::string Authorizer::Summary() const {
  if (!enabled()) return "off (no --auth_file: every caller may do everything)";
  std::shared_ptr<const AuthPolicy> p = policy();
  return absl::StrCat(p->tokens.size(), " token(s) and ", p->identities.size(),
                      " certificate identit", p->identities.size() == 1 ? "y" : "ies", " from ",
                      options_.file);
}

absl::StatusOr<Caller> Authorizer::Authenticate(const grpc::ServerContextBase& context) const {
  if (!enabled()) return Caller();
  std::shared_ptr<const AuthPolicy> p = policy();
  bool malformed = false;
  std::optional<std::string> token = BearerToken(context, &malformed);
  if (malformed) {
    return absl::UnauthenticatedError("authorization metadata: expected 'Bearer <token>'");
  }
  if (token.has_value()) {
    auto it = p->tokens.find(Sha256(*token));
    if (it == p->tokens.end()) {
      return absl::UnauthenticatedError("authorization: unknown token");
    }
    // The principal lives as long as the policy it belongs to.
    return Caller(std::shared_ptr<const Principal>(p, &it->second), options_.read_outside_prefix);
  }
  std::shared_ptr<const grpc::AuthContext> auth = context.auth_context();
  if (auth != nullptr && auth->IsPeerAuthenticated()) {
    for (const char* property : {"x509_common_name", "x509_subject_alternative_name"}) {
      for (const grpc::string_ref& value : auth->FindPropertyValues(property)) {
        auto it = p->identities.find(absl::string_view(value.data(), value.size()));
        if (it != p->identities.end()) {
          return Caller(std::shared_ptr<const Principal>(p, &it->second),
                        options_.read_outside_prefix);
        }
      }
    }
    return absl::UnauthenticatedError(
        "client certificate: neither its CN nor a SAN is listed in the auth file");
  }
  return absl::UnauthenticatedError(
      "no credentials: send 'authorization: Bearer <token>' metadata or a client certificate");
}

}  // namespace frametree::server
