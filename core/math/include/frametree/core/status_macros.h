// Small helpers for absl::Status propagation (Abseil 20220623 ships none).
#ifndef FRAMETREE_CORE_STATUS_MACROS_H_
#define FRAMETREE_CORE_STATUS_MACROS_H_

#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

// Evaluates `expr` (an absl::Status); returns it from the enclosing function if it is not OK.
#define FRAMETREE_RETURN_IF_ERROR(expr)                    \
  do {                                                     \
    const ::absl::Status frametree_status_ = (expr);       \
    if (!frametree_status_.ok()) return frametree_status_; \
  } while (false)

#define FRAMETREE_STATUS_MACROS_CONCAT_INNER_(a, b) a##b
#define FRAMETREE_STATUS_MACROS_CONCAT_(a, b) FRAMETREE_STATUS_MACROS_CONCAT_INNER_(a, b)

// `FRAMETREE_ASSIGN_OR_RETURN(auto x, F());` evaluates F() (an absl::StatusOr<T>); on error
// returns its status from the enclosing function, otherwise moves the value into `x`.
#define FRAMETREE_ASSIGN_OR_RETURN(lhs, expr)                                                      \
  FRAMETREE_ASSIGN_OR_RETURN_IMPL_(FRAMETREE_STATUS_MACROS_CONCAT_(frametree_statusor_, __LINE__), \
                                   lhs, expr)

#define FRAMETREE_ASSIGN_OR_RETURN_IMPL_(statusor, lhs, expr) \
  auto statusor = (expr);                                     \
  if (!statusor.ok()) return std::move(statusor).status();    \
  lhs = std::move(statusor).value()

#endif  // FRAMETREE_CORE_STATUS_MACROS_H_
