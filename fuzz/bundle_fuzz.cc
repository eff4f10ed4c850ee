// Fuzz target: the bytes of a model bundle file through DecodeBundle
// (trailer, checksum, parse, ValidateBundle). The trailer's checksum would
// turn away nearly every mutated input before the parser, so an input whose
// first byte is odd gets a correct trailer appended to the rest: then the
// payload parser and ValidateBundle see the mutations too. A bundle that
// decodes is built into an engine with LoadEngine.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>

#include "engine/identify/registry.h"
#include "engine/model/bundle_file.h"

namespace {

void AppendTrailer(std::string* bytes) {
  const uint64_t length = bytes->size();
  const uint32_t crc = wentwrong::model::Crc32c(*bytes);
  // Field kTrailerField, wire type 2: the tag varint, then the length 16.
  uint64_t tag = (uint64_t{wentwrong::model::kTrailerField} << 3) | 2;
  while (tag >= 0x80) {
    bytes->push_back(static_cast<char>((tag & 0x7f) | 0x80));
    tag >>= 7;
  }
  bytes->push_back(static_cast<char>(tag));
  bytes->push_back(16);
  bytes->append("wwck", 4);
  for (int i = 0; i < 8; ++i) {
    bytes->push_back(static_cast<char>((length >> (8 * i)) & 0xff));
  }
  for (int i = 0; i < 4; ++i) {
    bytes->push_back(static_cast<char>((crc >> (8 * i)) & 0xff));
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  std::string bytes(reinterpret_cast<const char*>(data) + 1, size - 1);
  if ((data[0] & 1) != 0) AppendTrailer(&bytes);
  auto bundle = wentwrong::model::DecodeBundle(bytes, "fuzz.pb");
  if (!bundle.ok()) return 0;
  (void)wentwrong::LoadEngine(*bundle);
  return 0;
}
