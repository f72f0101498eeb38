#include "server/protobuf_log.h"

#include <google/protobuf/stubs/logging.h>

#include <cstdint>
#include <string>

#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "server/log.h"

namespace frametree::server {
namespace {

constexpr absl::Duration kEvery = absl::Seconds(10);

ABSL_CONST_INIT absl::Mutex mu(absl::kConstInit);
absl::Time last_logged ABSL_GUARDED_BY(mu) = absl::InfinitePast();
int64_t suppressed ABSL_GUARDED_BY(mu) = 0;

void RateLimited(google::protobuf::LogLevel level, const char* filename, int line,
                 const std::string& message) {
  const LogLevel ours = level == google::protobuf::LOGLEVEL_INFO      ? LogLevel::kInfo
                        : level == google::protobuf::LOGLEVEL_WARNING ? LogLevel::kWarning
                                                                      : LogLevel::kError;
  // A fatal message is the reason printed before protobuf aborts: never dropped.
  if (level == google::protobuf::LOGLEVEL_FATAL) {
    LogLine(ours, absl::StrCat("protobuf ", filename, ":", line, ": ", message));
    return;
  }
  int64_t dropped = 0;
  {
    absl::MutexLock lock(&mu);
    const absl::Time now = absl::Now();
    if (now < last_logged + kEvery) {
      ++suppressed;
      return;
    }
    last_logged = now;
    dropped = suppressed;
    suppressed = 0;
  }
  LogLine(ours, absl::StrCat("protobuf ", filename, ":", line, ": ", message,
                             dropped > 0 ? absl::StrCat(" (", dropped, " more since the last one)")
                                         : std::string()));
}

}  // namespace

void LimitProtobufLogs() { google::protobuf::SetLogHandler(&RateLimited); }

}  // namespace frametree::server
