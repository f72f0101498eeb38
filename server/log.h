// A small logging facility for the server binary (this Abseil has no absl/log). One line per
// message on stderr: "2026-12-14T22:50:01.123456Z I message". The core never logs.
#ifndef FRAMETREE_SERVER_LOG_H_
#define FRAMETREE_SERVER_LOG_H_

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace frametree::server {

enum class LogLevel { kInfo, kWarning, kError };

void LogLine(LogLevel level, absl::string_view message);

template <typename... Args>
void LogInfo(const Args&... args) {
  LogLine(LogLevel::kInfo, absl::StrCat(args...));
}
template <typename... Args>
void LogWarning(const Args&... args) {
  LogLine(LogLevel::kWarning, absl::StrCat(args...));
}
template <typename... Args>
void LogError(const Args&... args) {
  LogLine(LogLevel::kError, absl::StrCat(args...));
}

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_LOG_H_
