// The data set folder: dataset.json, manifest.jsonl and episodes/<id>.jsonl,
// every record in protobuf's JSON mapping (see docs/dataset.md).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "wentwrong/v1/dataset.pb.h"

namespace wentwrong {

// DatasetInfo.observation_kind values.
inline constexpr char kManipulationKind[] = "manipulation";
inline constexpr char kGenericKind[] = "generic";
// The highest action phase (push and put-down have six).
inline constexpr uint32_t kMaxActionPhase = 6;

// One episode: its manifest line and its steps in time order.
struct Episode {
  v1::EpisodeInfo info;
  std::vector<v1::EpisodeStep> steps;
};

struct Dataset {
  v1::DatasetInfo info;
  std::vector<Episode> episodes;  // in manifest order
};

// Limits a reader enforces so that a hostile or broken file cannot exhaust
// memory. Every field has the documented default.
struct DatasetReadOptions {
  // Longest line accepted in any .jsonl file, bytes.
  size_t max_line_bytes = 4 << 20;
  // Most episodes in a manifest.
  size_t max_episodes = 100'000;
  // Most steps in one episode.
  size_t max_steps_per_episode = 1'000'000;
  // Threads reading episode files in parallel; 0: one per core. The result
  // and the error reported (that of the first bad episode in manifest
  // order) do not depend on it.
  size_t threads = 0;
};

// Reads and validates the data set in `dir`. On success every episode has at
// least one step, times strictly increase, every label and cause is one of
// info.classes, numeric fields are finite and the observation kind matches
// info.observation_kind. On failure returns InvalidArgument (or NotFound for
// a missing file) whose message names the file, the line and the field.
[[nodiscard]] absl::StatusOr<Dataset> ReadDataset(
    const std::filesystem::path& dir, const DatasetReadOptions& options = {});

// Checks the data set's shared info: at least one class, class names unique
// and non-empty, observation_kind "manipulation" or "generic", and for
// generic sets at least one column, column names unique and categorical
// values unique. InvalidArgument naming the field.
[[nodiscard]] absl::Status ValidateDatasetInfo(const v1::DatasetInfo& info);

// Checks one episode against the data set's info, as ReadDataset does: a
// safe id, a known cause, at least one step, info.steps equal to the number
// of steps, onset and cause steps inside the episode, and every step valid
// (kind, finite values, known label, strictly increasing times; generic
// steps carry exactly info.numeric_names and declared categorical values).
// `where` prefixes the error message (e.g. the file name).
[[nodiscard]] absl::Status ValidateEpisode(const v1::DatasetInfo& info,
                                           const Episode& episode,
                                           const std::string& where);

// Writes `dataset` to `dir` (created if needed; existing files of the same
// names are replaced). Validates first: an invalid data set writes nothing.
[[nodiscard]] absl::Status WriteDataset(const Dataset& dataset,
                                        const std::filesystem::path& dir);

// Index of `label` in info.classes, or -1.
int ClassIndex(const v1::DatasetInfo& info, const std::string& label);

}  // namespace wentwrong
