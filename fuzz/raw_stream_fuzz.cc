// Fuzz target: the bytes of a raw stream file (raw/<id>.rawpb) through
// ReadRawStream. The bytes go to one temporary file per process, rewritten
// for each input and removed at exit.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "engine/data/raw_stream.h"

namespace {

struct TempFile {
  std::filesystem::path path =
      std::filesystem::temp_directory_path() /
      ("wentwrong_raw_stream_fuzz_" + std::to_string(::getpid()) + ".rawpb");
  ~TempFile() {
    std::error_code ignored;
    std::filesystem::remove(path, ignored);
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static TempFile* file = [] {
    static TempFile f;
    return &f;
  }();
  {
    std::ofstream out(file->path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data),
              static_cast<std::streamsize>(size));
    if (!out) std::abort();
  }
  wentwrong::RawStreamReadOptions options;
  options.max_record_bytes = 1 << 16;
  options.max_records = 10'000;
  (void)wentwrong::ReadRawStream(file->path, options);
  return 0;
}
