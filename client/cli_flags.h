// The CLI's flags, defined in cli_main.cc (so that --help lists them together) and read by
// the subcommands.
#ifndef FRAMETREE_CLIENT_CLI_FLAGS_H_
#define FRAMETREE_CLIENT_CLI_FLAGS_H_

#include <cstdint>
#include <string>

#include "absl/flags/declare.h"
#include "absl/time/time.h"

ABSL_DECLARE_FLAG(std::string, server);
ABSL_DECLARE_FLAG(std::string, ca);
ABSL_DECLARE_FLAG(std::string, cert);
ABSL_DECLARE_FLAG(std::string, key);
ABSL_DECLARE_FLAG(bool, tls);
ABSL_DECLARE_FLAG(std::string, tls_server_name);
ABSL_DECLARE_FLAG(std::string, token_file);
ABSL_DECLARE_FLAG(absl::Duration, timeout);
ABSL_DECLARE_FLAG(bool, json);
ABSL_DECLARE_FLAG(std::string, parent);
ABSL_DECLARE_FLAG(std::string, translation);
ABSL_DECLARE_FLAG(std::string, quaternion);
ABSL_DECLARE_FLAG(std::string, rpy);
ABSL_DECLARE_FLAG(std::string, axis_angle);
ABSL_DECLARE_FLAG(bool, degrees);
ABSL_DECLARE_FLAG(bool, static);
ABSL_DECLARE_FLAG(std::string, stamp);
ABSL_DECLARE_FLAG(std::string, authority);
ABSL_DECLARE_FLAG(bool, recursive);
ABSL_DECLARE_FLAG(int64_t, at_revision);
ABSL_DECLARE_FLAG(bool, dot);
ABSL_DECLARE_FLAG(std::string, at);
ABSL_DECLARE_FLAG(bool, latest_common);
ABSL_DECLARE_FLAG(bool, matrix);
ABSL_DECLARE_FLAG(bool, path);
ABSL_DECLARE_FLAG(std::string, csv);
ABSL_DECLARE_FLAG(int64_t, count);
ABSL_DECLARE_FLAG(absl::Duration, duration);
ABSL_DECLARE_FLAG(int64_t, from_revision);
ABSL_DECLARE_FLAG(std::string, root);
ABSL_DECLARE_FLAG(absl::Duration, interval);
ABSL_DECLARE_FLAG(absl::Duration, staleness_bound);
ABSL_DECLARE_FLAG(int32_t, retained_revisions);

#endif  // FRAMETREE_CLIENT_CLI_FLAGS_H_
