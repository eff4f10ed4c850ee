// Model bundle files: one trained engine per file, models/<name>/<version>/
// <engine>.pb.
//
// A bundle file is the binary protobuf serialisation of v1::ModelBundle
// followed by an integrity trailer. The trailer is itself a protobuf field
// (number kTrailerField, length-delimited) that ModelBundle does not declare,
// so the whole file still parses as a ModelBundle with any protobuf tool; its
// 16 bytes are the magic "wwck", the payload length (uint64, little-endian)
// and the CRC-32C of the payload (uint32, little-endian). A truncated file
// loses or misplaces its trailer and a flipped byte breaks the checksum; both
// are refused before the payload is parsed.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::model {

// The value of ModelBundle.format this build reads and writes.
inline constexpr char kBundleFormat[] = "wentwrong.model.v1";
// The protobuf field number that carries the integrity trailer.
inline constexpr uint32_t kTrailerField = 536870911;  // the largest allowed

struct BundleReadOptions {
  // Largest bundle file accepted, bytes (default 512 MiB). Larger files are
  // refused with ResourceExhausted before they are read.
  uint64_t max_bytes = uint64_t{512} << 20;
};

// CRC-32C (Castagnoli) of `data`, as used by the trailer.
uint32_t Crc32c(std::string_view data);

// Checks what every loadable bundle must hold: format == kBundleFormat, an
// engine name, at least two classes with distinct non-empty names, a schema
// with an encoder and at least one feature, and parameter tensors whose
// shapes match their value counts. InvalidArgument naming the field.
[[nodiscard]] absl::Status ValidateBundle(const v1::ModelBundle& bundle);

// The bytes of a bundle file for `bundle` (payload and trailer).
// InvalidArgument if the bundle does not validate.
[[nodiscard]] absl::StatusOr<std::string> EncodeBundle(
    const v1::ModelBundle& bundle);

// Parses the bytes of a bundle file; `where` names it in errors.
// DataLoss for a missing or misplaced trailer (a truncated or foreign file)
// or a checksum mismatch (a corrupted file), InvalidArgument for a payload
// that does not parse or validate.
[[nodiscard]] absl::StatusOr<v1::ModelBundle> DecodeBundle(
    std::string_view bytes, const std::string& where);

// Writes `bundle` to `path` atomically (a temporary file in the same folder,
// then a rename). InvalidArgument if it does not validate, Internal for an
// I/O failure naming the file.
[[nodiscard]] absl::Status SaveBundle(const v1::ModelBundle& bundle,
                                      const std::filesystem::path& path);

// Reads and checks the bundle at `path`. NotFound if it does not exist,
// ResourceExhausted if it is larger than options.max_bytes, else as
// DecodeBundle; every message names the file.
[[nodiscard]] absl::StatusOr<v1::ModelBundle> LoadBundle(
    const std::filesystem::path& path, const BundleReadOptions& options = {});

// Reads a whole file of at most `max_bytes` bytes (shared by the model set
// code). NotFound, ResourceExhausted or Internal naming the file.
[[nodiscard]] absl::StatusOr<std::string> ReadFileBytes(
    const std::filesystem::path& path, uint64_t max_bytes);

// Writes `bytes` to `path` atomically (temporary file, then rename).
[[nodiscard]] absl::Status WriteFileAtomically(
    const std::filesystem::path& path, std::string_view bytes);

}  // namespace wentwrong::model
