// Reading and writing the data set folder (docs/dataset.md).
#include "engine/data/dataset.h"

#include <algorithm>
#include <fstream>
#include <optional>
#include <string>
#include <system_error>
#include <thread>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/data/json_lines.h"
#include "engine/data/validate.h"

namespace wentwrong {
namespace {

namespace fs = std::filesystem;
using data_internal::LineReader;

constexpr char kInfoFile[] = "dataset.json";
constexpr char kManifestFile[] = "manifest.jsonl";
constexpr char kEpisodesDir[] = "episodes";

std::string EpisodeFileName(const std::string& id) {
  return absl::StrCat(id, ".jsonl");
}

// Prefixes a status message with `where` (keeps the code).
absl::Status Annotate(const absl::Status& status, absl::string_view where) {
  if (status.ok()) return status;
  return absl::Status(status.code(),
                      absl::StrCat(where, ": ", status.message()));
}

absl::StatusOr<std::ifstream> Open(const fs::path& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    return absl::NotFoundError(absl::StrCat(path.string(), ": not found"));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(absl::StrCat(path.string(), ": cannot open"));
  }
  return in;
}

absl::StatusOr<v1::DatasetInfo> ReadInfo(const fs::path& dir,
                                         const DatasetReadOptions& options) {
  const fs::path path = dir / kInfoFile;
  WW_ASSIGN_OR_RETURN(std::ifstream in, Open(path));
  // dataset.json may be pretty-printed: join its lines, bounded in total.
  std::string text, line;
  LineReader reader(in, options.max_line_bytes);
  while (true) {
    auto more = reader.Next(&line);
    if (!more.ok()) return Annotate(more.status(), path.string());
    if (!*more) break;
    if (text.size() + line.size() > options.max_line_bytes) {
      return absl::InvalidArgumentError(
          absl::StrCat(path.string(), ": longer than ", options.max_line_bytes,
                       " bytes (max_line_bytes)"));
    }
    absl::StrAppend(&text, line, "\n");
  }
  v1::DatasetInfo info;
  WW_RETURN_IF_ERROR(
      Annotate(data_internal::ParseJson(text, &info), path.string()));
  return info;
}

// A manifest line and where it came from.
struct ManifestEntry {
  v1::EpisodeInfo info;
  int line = 0;
};

absl::StatusOr<std::vector<ManifestEntry>> ReadManifest(
    const fs::path& dir, const v1::DatasetInfo& info,
    const DatasetReadOptions& options) {
  const fs::path path = dir / kManifestFile;
  WW_ASSIGN_OR_RETURN(std::ifstream in, Open(path));
  LineReader reader(in, options.max_line_bytes);
  std::vector<ManifestEntry> entries;
  absl::flat_hash_map<std::string, int> lines_by_id;
  std::string line;
  while (true) {
    auto more = reader.Next(&line);
    if (!more.ok()) return Annotate(more.status(), path.string());
    if (!*more) break;
    if (data_internal::IsBlank(line)) continue;
    const std::string where =
        absl::StrCat(path.string(), ":", reader.line_number());
    if (entries.size() >= options.max_episodes) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": more than ", options.max_episodes,
                       " episodes (max_episodes)"));
    }
    ManifestEntry entry;
    entry.line = reader.line_number();
    WW_RETURN_IF_ERROR(
        Annotate(data_internal::ParseJson(line, &entry.info), where));
    WW_RETURN_IF_ERROR(
        data_internal::ValidateEpisodeInfo(info, entry.info, where));
    const auto [it, inserted] =
        lines_by_id.emplace(entry.info.id(), entry.line);
    if (!inserted) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": duplicate id \"", entry.info.id(),
                       "\" (first on line ", it->second, ")"));
    }
    entries.push_back(std::move(entry));
  }
  return entries;
}

absl::StatusOr<std::vector<v1::EpisodeStep>> ReadSteps(
    const fs::path& path, const v1::DatasetInfo& info,
    const DatasetReadOptions& options) {
  WW_ASSIGN_OR_RETURN(std::ifstream in, Open(path));
  LineReader reader(in, options.max_line_bytes);
  std::vector<v1::EpisodeStep> steps;
  std::optional<double> previous_t;
  std::string line;
  while (true) {
    auto more = reader.Next(&line);
    if (!more.ok()) return Annotate(more.status(), path.string());
    if (!*more) break;
    if (data_internal::IsBlank(line)) continue;
    const std::string where =
        absl::StrCat(path.string(), ":", reader.line_number());
    if (steps.size() >= options.max_steps_per_episode) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": more than ", options.max_steps_per_episode,
                       " steps (max_steps_per_episode)"));
    }
    v1::EpisodeStep& step = steps.emplace_back();
    WW_RETURN_IF_ERROR(Annotate(data_internal::ParseJson(line, &step), where));
    WW_RETURN_IF_ERROR(
        data_internal::ValidateStep(info, step, previous_t, where));
    previous_t = step.observation().t();
  }
  if (in.bad()) {
    return absl::DataLossError(absl::StrCat(path.string(), ": read error"));
  }
  return steps;
}

// Reads and checks the file of one manifest entry into *episode.
absl::Status ReadEpisode(const fs::path& dir, const ManifestEntry& entry,
                         const v1::DatasetInfo& info,
                         const DatasetReadOptions& options, Episode* episode) {
  const std::string where =
      absl::StrCat((dir / kManifestFile).string(), ":", entry.line);
  const fs::path path = dir / kEpisodesDir / EpisodeFileName(entry.info.id());
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    return absl::NotFoundError(absl::StrCat(where, ": episode \"",
                                            entry.info.id(), "\" has no file ",
                                            path.string()));
  }
  WW_ASSIGN_OR_RETURN(episode->steps, ReadSteps(path, info, options));
  if (episode->steps.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": empty episode: it has no steps"));
  }
  WW_RETURN_IF_ERROR(data_internal::ValidateStepCount(
      entry.info, episode->steps.size(),
      absl::StrCat(where, " (", path.string(), ")")));
  episode->info = entry.info;
  return absl::OkStatus();
}

// Writes `lines` to `path` through a temporary file renamed into place.
absl::Status WriteLines(const fs::path& path,
                        const std::vector<std::string>& lines) {
  const fs::path tmp = fs::path(path).concat(".tmp");
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) {
      return absl::InternalError(
          absl::StrCat(tmp.string(), ": cannot open for writing"));
    }
    for (const std::string& line : lines) out << line << '\n';
    out.flush();
    if (!out) {
      return absl::InternalError(absl::StrCat(tmp.string(), ": write failed"));
    }
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    return absl::InternalError(
        absl::StrCat(path.string(), ": cannot replace: ", ec.message()));
  }
  return absl::OkStatus();
}

absl::Status ValidateForWrite(const Dataset& dataset) {
  WW_RETURN_IF_ERROR(ValidateDatasetInfo(dataset.info));
  absl::flat_hash_set<std::string> ids;
  for (size_t i = 0; i < dataset.episodes.size(); ++i) {
    const Episode& episode = dataset.episodes[i];
    const std::string where =
        absl::StrCat("episode ", i, " \"", episode.info.id(), "\"");
    WW_RETURN_IF_ERROR(ValidateEpisode(dataset.info, episode, where));
    if (!ids.insert(episode.info.id()).second) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": duplicate id"));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<Dataset> ReadDataset(const fs::path& dir,
                                    const DatasetReadOptions& options) {
  Dataset dataset;
  WW_ASSIGN_OR_RETURN(dataset.info, ReadInfo(dir, options));
  WW_RETURN_IF_ERROR(Annotate(ValidateDatasetInfo(dataset.info), dir.string()));
  WW_ASSIGN_OR_RETURN(std::vector<ManifestEntry> entries,
                      ReadManifest(dir, dataset.info, options));
  dataset.episodes.resize(entries.size());
  std::vector<absl::Status> statuses(entries.size());
  size_t threads = options.threads > 0 ? options.threads
                                       : std::thread::hardware_concurrency();
  threads = std::clamp<size_t>(threads, 1, std::max<size_t>(entries.size(), 1));
  // Thread k reads episodes k, k + threads, ... and stops at its first
  // error; the error of the earliest failing episode is then always found.
  auto read_some = [&](size_t first) {
    for (size_t i = first; i < entries.size(); i += threads) {
      statuses[i] = ReadEpisode(dir, entries[i], dataset.info, options,
                                &dataset.episodes[i]);
      if (!statuses[i].ok()) return;
    }
  };
  std::vector<std::thread> pool;
  for (size_t k = 1; k < threads; ++k) pool.emplace_back(read_some, k);
  read_some(0);
  for (std::thread& t : pool) t.join();
  for (const absl::Status& status : statuses) WW_RETURN_IF_ERROR(status);
  return dataset;
}

absl::Status WriteDataset(const Dataset& dataset, const fs::path& dir) {
  WW_RETURN_IF_ERROR(ValidateForWrite(dataset));
  std::error_code ec;
  fs::create_directories(dir / kEpisodesDir, ec);
  if (ec) {
    return absl::InternalError(absl::StrCat((dir / kEpisodesDir).string(),
                                            ": cannot create: ", ec.message()));
  }
  std::vector<std::string> lines;
  for (const Episode& episode : dataset.episodes) {
    lines.clear();
    lines.reserve(episode.steps.size());
    for (const v1::EpisodeStep& step : episode.steps) {
      WW_ASSIGN_OR_RETURN(lines.emplace_back(), data_internal::ToJson(step));
    }
    WW_RETURN_IF_ERROR(WriteLines(
        dir / kEpisodesDir / EpisodeFileName(episode.info.id()), lines));
  }
  lines.clear();
  for (const Episode& episode : dataset.episodes) {
    WW_ASSIGN_OR_RETURN(lines.emplace_back(),
                        data_internal::ToJson(episode.info));
  }
  WW_RETURN_IF_ERROR(WriteLines(dir / kManifestFile, lines));
  WW_ASSIGN_OR_RETURN(std::string info, data_internal::ToJson(dataset.info));
  return WriteLines(dir / kInfoFile, {info});
}

}  // namespace wentwrong
