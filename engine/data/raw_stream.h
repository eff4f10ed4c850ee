// Raw sensor streams on disk: a data set folder may hold, beside
// episodes/<id>.jsonl, raw/<id>.rawpb with the episode's raw samples
// (raw.proto) in time order. The file is the line "wentwrong.raw.v1\n"
// followed by length-delimited RawSample messages (a varint length, then
// the message). docs/dataset.md describes it.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "wentwrong/v1/raw.pb.h"

namespace wentwrong {

inline constexpr char kRawStreamMagic[] = "wentwrong.raw.v1\n";

// raw/<episode_id>.rawpb under the data set folder `dir`.
std::filesystem::path RawStreamPath(const std::filesystem::path& dir,
                                    const std::string& episode_id);

struct RawStreamReadOptions {
  // Largest single record accepted, bytes.
  uint32_t max_record_bytes = 1 << 20;
  // Most records in one file.
  uint64_t max_records = 10'000'000;
};

// Writes `samples` to `path` (creating raw/ if needed).
[[nodiscard]] absl::Status WriteRawStream(
    const std::filesystem::path& path,
    const std::vector<v1::RawSample>& samples);

// Reads a file WriteRawStream wrote. NotFound when it does not exist;
// InvalidArgument naming the file and the record for a wrong magic line, a
// truncated or oversize record or one that does not parse.
[[nodiscard]] absl::StatusOr<std::vector<v1::RawSample>> ReadRawStream(
    const std::filesystem::path& path,
    const RawStreamReadOptions& options = {});

}  // namespace wentwrong
