// The protobuf messages of the gRPC methods, parsed and serialized by the
// service itself: AnomalyService is registered with raw (ByteBuffer)
// methods, because gRPC's callback API reports a request that does not
// parse exactly as it reports the end of the stream (OnReadDone(false)),
// and a unary request that does not parse with an empty UNIMPLEMENTED.
// Parsing here tells them apart. Thread-safe (pure functions).
#pragma once

#include <string>

#include "grpcpp/grpcpp.h"
#include "grpcpp/impl/codegen/proto_utils.h"

namespace wentwrong::service {

// Parses `buffer` into `message`; false (and `message` cleared) when its
// bytes are not one. `buffer` is left empty either way.
template <typename T>
bool ParseBuffer(grpc::ByteBuffer* buffer, T* message) {
  const grpc::Status status =
      grpc::SerializationTraits<T>::Deserialize(buffer, message);
  buffer->Clear();
  if (!status.ok()) message->Clear();
  return status.ok();
}

// Serializes `message` into `buffer`; an error status when it cannot be
// (more than 2 GiB).
template <typename T>
grpc::Status SerializeBuffer(const T& message, grpc::ByteBuffer* buffer) {
  bool own = false;
  return grpc::SerializationTraits<T>::Serialize(message, buffer, &own);
}

// INVALID_ARGUMENT for a request of `bytes` bytes that is not a `type`
// message, `where` saying where in the call it came ("after seq 3").
inline grpc::Status Malformed(const std::string& type, size_t bytes,
                              const std::string& where) {
  return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                      "a request of " + std::to_string(bytes) + " bytes" +
                          (where.empty() ? "" : " " + where) +
                          " does not parse as " + type +
                          " (malformed protobuf, or another message type)");
}

}  // namespace wentwrong::service
