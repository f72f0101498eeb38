// Who may call what: bearer tokens and mTLS identities, each with a role and optional frame-name
// prefixes, read from one file (the auth file) and reloaded on SIGHUP.
//
// The file has one credential per line; '#' starts a comment:
//
//   <credential>         <name>     <role>  [<prefix> ...]
//   sha256:<64 hex>      planner    read
//   sha256:<64 hex>      robot1     write   robot1/
//   x509:robot2.example  robot2     write   robot2/ shared/robot2/
//
// `sha256:` is the SHA-256 of a bearer token, in hex (`printf %s "$TOKEN" | sha256sum`): the
// file never holds a token itself. `x509:` names a client certificate's subject CN or one of
// its subject alternative names (mTLS only). Roles are cumulative: `read` may look up, apply,
// compose, list and watch; `write` may also put and delete; `admin` may also read stats and
// set per-frame history limits. Without prefixes a credential covers every frame; with them,
// only frames whose names start with one of them (a plain string prefix: end it with '/').
//
// A caller is identified by its `authorization: Bearer <token>` metadata if it sends one (an
// unknown token is refused even when its certificate is known), else by its certificate.
#ifndef FRAMETREE_SERVER_AUTH_H_
#define FRAMETREE_SERVER_AUTH_H_

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"

namespace frametree::server {

enum class Role : int { kRead = 1, kWrite = 2, kAdmin = 3 };
absl::string_view RoleName(Role role);

struct Principal {
  std::string name;
  Role role = Role::kRead;
  // Empty: every frame.
  std::vector<std::string> prefixes;

  bool Covers(absl::string_view frame) const;
  // "role write, frames robot1/ or robot2/" / "role read, every frame".
  std::string Describe() const;
};

// The parsed auth file.
struct AuthPolicy {
  // Keyed by the 32-byte SHA-256 digest of the token.
  absl::flat_hash_map<std::string, Principal> tokens;
  // Keyed by certificate CN / SAN.
  absl::flat_hash_map<std::string, Principal> identities;

  // Errors name `source` and the line: INVALID_ARGUMENT.
  static absl::StatusOr<AuthPolicy> Parse(absl::string_view text, absl::string_view source);
  // NOT_FOUND / PERMISSION_DENIED if the file cannot be read, else as Parse.
  static absl::StatusOr<AuthPolicy> Load(const std::string& path);
};

// The SHA-256 of `data` (32 raw bytes) and its lowercase hex form.
std::string Sha256(absl::string_view data);
std::string Sha256Hex(absl::string_view data);

// The identity of one call, and what it may touch. A default-constructed Caller is the caller
// of a server without an auth file: everything is allowed.
class Caller {
 public:
  Caller() = default;
  Caller(std::shared_ptr<const Principal> principal, bool read_outside_prefix)
      : principal_(std::move(principal)), read_outside_prefix_(read_outside_prefix) {}

  // False when the server has no auth file.
  bool authenticated() const { return principal_ != nullptr; }
  // The credential's name ("" when not authenticated).
  const std::string& name() const;

  // PERMISSION_DENIED unless the role is at least `role`; names the method and the role.
  absl::Status Require(Role role, absl::string_view method) const;
  bool MayRead(absl::string_view frame) const;
  bool MayWrite(absl::string_view frame) const;
  // PERMISSION_DENIED naming the frame, the field it came from, the name and the role.
  absl::Status CheckRead(absl::string_view frame, absl::string_view field) const;
  absl::Status CheckWrite(absl::string_view frame, absl::string_view field) const;

 private:
  absl::Status Denied(absl::string_view verb, absl::string_view frame,
                      absl::string_view field) const;
  std::shared_ptr<const Principal> principal_;
  bool read_outside_prefix_ = false;
};

struct AuthOptions {
  // The auth file; "" = no authorization (every caller may do everything).
  std::string file;
  // Whether a credential limited to prefixes may read (look up, list, watch) frames outside
  // them. Writes are always limited to the prefixes.
  bool read_outside_prefix = false;
};

class Authorizer {
 public:
  // Loads the file (if any); fails as AuthPolicy::Load.
  static absl::StatusOr<std::shared_ptr<Authorizer>> Create(AuthOptions options);

  bool enabled() const { return !options_.file.empty(); }
  const AuthOptions& options() const { return options_; }

  // Re-reads the file. On error the policy in force stays and the error is returned.
  absl::Status Reload();
  // Counts of the policy in force, for logs (never tokens).
  std::string Summary() const;

  // The caller of a call: UNAUTHENTICATED without a credential or with an unknown one.
  absl::StatusOr<Caller> Authenticate(const grpc::ServerContextBase& context) const;

 private:
  explicit Authorizer(AuthOptions options) : options_(std::move(options)) {}
  std::shared_ptr<const AuthPolicy> policy() const;

  const AuthOptions options_;
  mutable absl::Mutex mu_;
  std::shared_ptr<const AuthPolicy> policy_ ABSL_GUARDED_BY(mu_);
};

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_AUTH_H_
