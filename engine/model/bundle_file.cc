#include "engine/model/bundle_file.h"

#include <array>
#include <cstring>
#include <fstream>
#include <set>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "google/protobuf/io/coded_stream.h"
#include "google/protobuf/io/zero_copy_stream_impl_lite.h"

namespace wentwrong::model {
namespace {

constexpr char kMagic[] = "wwck";
constexpr size_t kTrailerBody = 16;  // magic 4 + length 8 + crc 4
constexpr size_t kTagBytes = 5;      // varint of (kTrailerField << 3 | 2)
constexpr size_t kTrailerBytes = kTagBytes + 1 + kTrailerBody;

std::array<uint32_t, 256> MakeCrcTable() {
  std::array<uint32_t, 256> table{};
  for (uint32_t i = 0; i < 256; ++i) {
    uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1) ? 0x82F63B78u ^ (c >> 1) : c >> 1;
    table[i] = c;
  }
  return table;
}

// The trailer's first six bytes: the field's tag and the body's length.
std::string TrailerPrefix() {
  std::string out;
  uint64_t tag = (uint64_t{kTrailerField} << 3) | 2;
  while (tag >= 0x80) {
    out.push_back(static_cast<char>((tag & 0x7F) | 0x80));
    tag >>= 7;
  }
  out.push_back(static_cast<char>(tag));
  out.push_back(static_cast<char>(kTrailerBody));
  return out;
}

void PutLittleEndian(uint64_t value, int bytes, std::string* out) {
  for (int i = 0; i < bytes; ++i) {
    out->push_back(static_cast<char>((value >> (8 * i)) & 0xFF));
  }
}

uint64_t GetLittleEndian(std::string_view bytes) {
  uint64_t value = 0;
  for (size_t i = 0; i < bytes.size(); ++i) {
    value |= uint64_t{static_cast<unsigned char>(bytes[i])} << (8 * i);
  }
  return value;
}

absl::Status ValidateTensor(const std::string& name, const v1::Tensor& t) {
  int64_t count = 1;
  for (int64_t d : t.shape()) {
    if (d < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("parameters[\"", name, "\"]: negative dimension ", d));
    }
    count *= d;
  }
  if (count != t.values_size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("parameters[\"", name, "\"]: shape holds ", count,
                     " values but ", t.values_size(), " are stored"));
  }
  return absl::OkStatus();
}

}  // namespace

uint32_t Crc32c(std::string_view data) {
  static const std::array<uint32_t, 256> kTable = MakeCrcTable();
  uint32_t crc = 0xFFFFFFFFu;
  for (unsigned char c : data) crc = kTable[(crc ^ c) & 0xFF] ^ (crc >> 8);
  return crc ^ 0xFFFFFFFFu;
}

absl::Status ValidateBundle(const v1::ModelBundle& bundle) {
  if (bundle.format() != kBundleFormat) {
    return absl::InvalidArgumentError(
        absl::StrCat("format is \"", bundle.format(), "\", expected \"",
                     kBundleFormat, "\""));
  }
  if (bundle.engine().empty()) {
    return absl::InvalidArgumentError("engine: missing");
  }
  if (bundle.classes_size() < 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "classes: ", bundle.classes_size(), " given, at least 2 needed"));
  }
  std::set<std::string> seen;
  for (int i = 0; i < bundle.classes_size(); ++i) {
    const std::string& c = bundle.classes(i);
    if (c.empty() || !seen.insert(c).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("classes[", i,
                       "]: ", c.empty() ? "empty" : "duplicate \"" + c + "\""));
    }
  }
  if (bundle.schema().encoder().empty()) {
    return absl::InvalidArgumentError("schema.encoder: missing");
  }
  if (bundle.schema().features_size() == 0) {
    return absl::InvalidArgumentError("schema.features: empty");
  }
  for (const auto& [name, tensor] : bundle.parameters()) {
    WW_RETURN_IF_ERROR(ValidateTensor(name, tensor));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> EncodeBundle(const v1::ModelBundle& bundle) {
  WW_RETURN_IF_ERROR(ValidateBundle(bundle));
  std::string payload;
  {
    google::protobuf::io::StringOutputStream stream(&payload);
    google::protobuf::io::CodedOutputStream coded(&stream);
    coded.SetSerializationDeterministic(true);
    if (!bundle.SerializeToCodedStream(&coded)) {
      return absl::InternalError("bundle does not serialise");
    }
  }
  const uint32_t crc = Crc32c(payload);
  const uint64_t size = payload.size();
  payload += TrailerPrefix();
  payload.append(kMagic, 4);
  PutLittleEndian(size, 8, &payload);
  PutLittleEndian(crc, 4, &payload);
  return payload;
}

absl::StatusOr<v1::ModelBundle> DecodeBundle(std::string_view bytes,
                                             const std::string& where) {
  const std::string prefix = TrailerPrefix();
  if (bytes.size() < kTrailerBytes ||
      bytes.substr(bytes.size() - kTrailerBytes, prefix.size()) != prefix ||
      bytes.substr(bytes.size() - kTrailerBody, 4) !=
          std::string_view(kMagic, 4)) {
    return absl::DataLossError(absl::StrCat(
        where,
        ": not a complete model bundle (no integrity trailer at the "
        "end; the file is truncated or of another kind)"));
  }
  const std::string_view body = bytes.substr(bytes.size() - kTrailerBody);
  const uint64_t size = GetLittleEndian(body.substr(4, 8));
  const uint32_t crc = static_cast<uint32_t>(GetLittleEndian(body.substr(12)));
  if (size != bytes.size() - kTrailerBytes) {
    return absl::DataLossError(
        absl::StrCat(where, ": payload is ", bytes.size() - kTrailerBytes,
                     " bytes but the trailer records ", size,
                     " (truncated or spliced file)"));
  }
  const std::string_view payload = bytes.substr(0, size);
  if (Crc32c(payload) != crc) {
    return absl::DataLossError(
        absl::StrCat(where, ": checksum mismatch (the file is corrupted)"));
  }
  v1::ModelBundle bundle;
  if (!bundle.ParseFromArray(payload.data(),
                             static_cast<int>(payload.size()))) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": payload is not a ModelBundle protobuf"));
  }
  absl::Status valid = ValidateBundle(bundle);
  if (!valid.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": ", valid.message()));
  }
  return bundle;
}

absl::StatusOr<std::string> ReadFileBytes(const std::filesystem::path& path,
                                          uint64_t max_bytes) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return absl::NotFoundError(absl::StrCat(path.string(), ": no such file"));
  }
  const uint64_t size = std::filesystem::file_size(path, ec);
  if (ec) {
    return absl::InternalError(
        absl::StrCat(path.string(), ": cannot stat: ", ec.message()));
  }
  if (size > max_bytes) {
    return absl::ResourceExhaustedError(
        absl::StrCat(path.string(), ": ", size,
                     " bytes, more than the limit of ", max_bytes));
  }
  std::ifstream in(path, std::ios::binary);
  std::string bytes(size, '\0');
  if (!in || !in.read(bytes.data(), static_cast<std::streamsize>(size))) {
    return absl::InternalError(absl::StrCat(path.string(), ": cannot read"));
  }
  return bytes;
}

absl::Status WriteFileAtomically(const std::filesystem::path& path,
                                 std::string_view bytes) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out ||
        !out.write(bytes.data(), static_cast<std::streamsize>(bytes.size())) ||
        !out.flush()) {
      return absl::InternalError(absl::StrCat(tmp.string(), ": cannot write"));
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    return absl::InternalError(absl::StrCat("cannot rename ", tmp.string(),
                                            " to ", path.string(), ": ",
                                            ec.message()));
  }
  return absl::OkStatus();
}

absl::Status SaveBundle(const v1::ModelBundle& bundle,
                        const std::filesystem::path& path) {
  absl::StatusOr<std::string> bytes = EncodeBundle(bundle);
  if (!bytes.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": ", bytes.status().message()));
  }
  return WriteFileAtomically(path, *bytes);
}

absl::StatusOr<v1::ModelBundle> LoadBundle(const std::filesystem::path& path,
                                           const BundleReadOptions& options) {
  WW_ASSIGN_OR_RETURN(std::string bytes,
                      ReadFileBytes(path, options.max_bytes));
  return DecodeBundle(bytes, path.string());
}

}  // namespace wentwrong::model
