// Early-return helpers for absl::Status chains (the Abseil in Debian
// bookworm does not ship its own).
#pragma once

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define WW_CONCAT_INNER_(a, b) a##b
#define WW_CONCAT_(a, b) WW_CONCAT_INNER_(a, b)

// Returns `expr` from the enclosing function if it is not OK.
#define WW_RETURN_IF_ERROR(expr)              \
  do {                                        \
    const ::absl::Status ww_status_ = (expr); \
    if (!ww_status_.ok()) return ww_status_;  \
  } while (false)

// WW_ASSIGN_OR_RETURN(auto x, MakeX()): declares x from an OK StatusOr or
// returns its status.
#define WW_ASSIGN_OR_RETURN(lhs, expr) \
  WW_ASSIGN_OR_RETURN_IMPL_(WW_CONCAT_(ww_statusor_, __LINE__), lhs, expr)
#define WW_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                              \
  if (!tmp.ok()) return std::move(tmp).status();  \
  lhs = std::move(tmp).value()
