// The one place where absl::StatusCode becomes a gRPC or an HTTP status.
#pragma once

#include <string>

#include "absl/status/status.h"
#include "grpcpp/support/status.h"

namespace wentwrong::service {

// The gRPC code of `code` (the two enums share values; the switch keeps
// the mapping explicit and reviewed).
grpc::StatusCode ToGrpcCode(absl::StatusCode code);

// A grpc::Status with the code and message of `status`.
grpc::Status ToGrpcStatus(const absl::Status& status);

// The canonical name of a gRPC code value ("INVALID_ARGUMENT"), for metric
// labels and JSON errors; "UNKNOWN" for a value out of range.
const char* GrpcCodeName(int code);
// The largest gRPC status code (UNAUTHENTICATED).
inline constexpr int kLastGrpcCode = 16;

// The HTTP status the JSON endpoints answer for `code` (the mapping of
// google.rpc.Code to HTTP): 400 for INVALID_ARGUMENT, 404 NOT_FOUND, 429
// RESOURCE_EXHAUSTED, 503 UNAVAILABLE, ...; 200 for OK.
int HttpStatusFor(absl::StatusCode code);

}  // namespace wentwrong::service
