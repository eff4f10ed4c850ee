// Raw stream files: a magic line, then varint-length-prefixed RawSample
// messages.
#include "engine/data/raw_stream.h"

#include <fstream>
#include <string>
#include <system_error>

#include "absl/strings/str_cat.h"

namespace wentwrong {
namespace {

namespace fs = std::filesystem;

constexpr size_t kMagicLength = sizeof(kRawStreamMagic) - 1;

void AppendVarint(uint64_t v, std::string* out) {
  while (v >= 0x80) {
    out->push_back(static_cast<char>((v & 0x7f) | 0x80));
    v >>= 7;
  }
  out->push_back(static_cast<char>(v));
}

enum class VarintRead { kOk, kEnd, kTruncated, kTooLong };

// Reads a varint of at most 10 bytes. kEnd: the stream ended before its
// first byte.
VarintRead ReadVarint(std::istream& in, uint64_t* v) {
  *v = 0;
  for (int i = 0; i < 10; ++i) {
    const int c = in.get();
    if (c == std::char_traits<char>::eof()) {
      return i == 0 ? VarintRead::kEnd : VarintRead::kTruncated;
    }
    *v |= static_cast<uint64_t>(c & 0x7f) << (7 * i);
    if ((c & 0x80) == 0) return VarintRead::kOk;
  }
  return VarintRead::kTooLong;
}

// `record` counts from 1; `offset` is where it starts in the file.
absl::Status Bad(const fs::path& path, uint64_t record, uint64_t offset,
                 const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(
      path.string(), ": record ", record, " (at byte ", offset, "): ", what));
}

}  // namespace

fs::path RawStreamPath(const fs::path& dir, const std::string& episode_id) {
  return dir / "raw" / absl::StrCat(episode_id, ".rawpb");
}

absl::Status WriteRawStream(const fs::path& path,
                            const std::vector<v1::RawSample>& samples) {
  std::error_code ec;
  if (path.has_parent_path()) fs::create_directories(path.parent_path(), ec);
  if (ec) {
    return absl::InternalError(absl::StrCat(path.parent_path().string(),
                                            ": cannot create: ", ec.message()));
  }
  const fs::path tmp = fs::path(path).concat(".tmp");
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) {
      return absl::InternalError(
          absl::StrCat(tmp.string(), ": cannot open for writing"));
    }
    out.write(kRawStreamMagic, kMagicLength);
    std::string record;
    std::string message;
    for (const v1::RawSample& sample : samples) {
      message.clear();
      if (!sample.SerializeToString(&message)) {
        out.close();
        fs::remove(tmp, ec);
        return absl::InternalError(
            absl::StrCat(path.string(), ": a sample at t = ", sample.t(),
                         " does not serialise"));
      }
      record.clear();
      AppendVarint(message.size(), &record);
      record += message;
      out.write(record.data(), static_cast<std::streamsize>(record.size()));
    }
    out.flush();
    if (!out) {
      out.close();
      fs::remove(tmp, ec);
      return absl::InternalError(absl::StrCat(tmp.string(), ": write failed"));
    }
  }
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    return absl::InternalError(
        absl::StrCat(path.string(), ": cannot replace: ", ec.message()));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<v1::RawSample>> ReadRawStream(
    const fs::path& path, const RawStreamReadOptions& options) {
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    return absl::NotFoundError(absl::StrCat(path.string(), ": no such file"));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::InternalError(
        absl::StrCat(path.string(), ": cannot open for reading"));
  }
  std::string magic(kMagicLength, '\0');
  in.read(magic.data(), static_cast<std::streamsize>(kMagicLength));
  if (static_cast<size_t>(in.gcount()) != kMagicLength ||
      magic != kRawStreamMagic) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(),
                     ": not a raw stream file (the first line "
                     "is not \"wentwrong.raw.v1\")"));
  }
  std::vector<v1::RawSample> samples;
  std::string message;
  uint64_t offset = kMagicLength;
  for (uint64_t record = 1;; ++record) {
    uint64_t length = 0;
    const VarintRead read = ReadVarint(in, &length);
    if (read == VarintRead::kEnd) break;
    if (read == VarintRead::kTruncated) {
      return Bad(path, record, offset, "truncated in its length");
    }
    if (read == VarintRead::kTooLong || length > options.max_record_bytes) {
      return Bad(path, record, offset,
                 read == VarintRead::kTooLong
                     ? std::string("its length is not a valid varint")
                     : absl::StrCat(length, " bytes, more than the limit of ",
                                    options.max_record_bytes));
    }
    if (record > options.max_records) {
      return Bad(
          path, record, offset,
          absl::StrCat("more records than the limit of ", options.max_records));
    }
    message.resize(length);
    in.read(message.data(), static_cast<std::streamsize>(length));
    if (static_cast<uint64_t>(in.gcount()) != length) {
      return Bad(
          path, record, offset,
          absl::StrCat("truncated: ", in.gcount(), " of ", length, " bytes"));
    }
    if (!samples.emplace_back().ParseFromString(message)) {
      return Bad(
          path, record, offset,
          absl::StrCat("does not parse as a RawSample (", length, " bytes)"));
    }
  }
  if (in.bad()) {
    return absl::InternalError(absl::StrCat(path.string(), ": read failed"));
  }
  return samples;
}

}  // namespace wentwrong
