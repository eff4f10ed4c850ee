// wentwrong import-csv: turns a CSV time series into a data set folder.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "engine/data/csv_import.h"
#include "engine/data/dataset.h"

namespace wentwrong::cli {
namespace {

constexpr char kUsage[] =
    "wentwrong import-csv --csv FILE --episode-column C --time-column C "
    "(--label-column C | --episode-label-column C) [--categorical C1,C2] "
    "[--safe-label NAME] --out DIR";

// The command line that remakes the set, without the output folder.
std::string Source(const Args& args) {
  std::vector<std::string> kept;
  for (size_t i = 0; i < args.size(); ++i) {
    if (args[i] == "--out") {
      ++i;
      continue;
    }
    if (args[i].rfind("--out=", 0) == 0) continue;
    kept.push_back(args[i]);
  }
  return absl::StrCat("wentwrong import-csv ", absl::StrJoin(kept, " "));
}

int Fail(const std::string& message) {
  std::fprintf(stderr, "wentwrong import-csv: %s\n", message.c_str());
  return 1;
}

}  // namespace

int RunImportCsv(const Args& args) {
  CsvImportOptions options;
  std::string csv, out, categorical;
  int64_t max_rows = static_cast<int64_t>(options.max_rows);
  int64_t max_columns = static_cast<int64_t>(options.max_columns);
  int64_t max_field_bytes = static_cast<int64_t>(options.max_field_bytes);
  FlagSet flags(kUsage);
  flags.AddString("csv", &csv, "the CSV file, with a header line");
  flags.AddString("out", &out, "folder to write the data set to");
  flags.AddString("episode-column", &options.episode_column,
                  "column naming each row's episode");
  flags.AddString("time-column", &options.time_column,
                  "column with the step time in seconds");
  flags.AddString("label-column", &options.label_column,
                  "column with each row's label");
  flags.AddString("episode-label-column", &options.episode_label_column,
                  "column with the episode's label, the same on all its rows; "
                  "every step of the episode gets it");
  flags.AddString("categorical", &categorical,
                  "comma-separated columns read as categories; every other "
                  "column is numeric");
  flags.AddString("safe-label", &options.safe_label,
                  "the label of safe steps (class 0)");
  flags.AddString("name", &options.name,
                  "data set name (dataset.json); default: the CSV file's stem");
  flags.AddString("scenario", &options.scenario,
                  "scenario written for every episode (manifest.jsonl)");
  flags.AddInt("max-rows", &max_rows, "most data rows accepted");
  flags.AddInt("max-columns", &max_columns, "most columns accepted");
  flags.AddInt("max-field-bytes", &max_field_bytes,
               "longest field accepted, bytes");
  for (const char* name : {"csv", "out", "episode-column", "time-column"}) {
    flags.Require(name);
  }
  absl::Status parsed = flags.Parse(args);
  if (flags.help_requested()) {
    std::printf("%s", flags.Usage().c_str());
    return 0;
  }
  if (parsed.ok() &&
      options.label_column.empty() == options.episode_label_column.empty()) {
    parsed = absl::InvalidArgumentError(
        "give exactly one of --label-column and --episode-label-column");
  }
  if (parsed.ok() && (max_rows < 1 || max_columns < 1 || max_field_bytes < 1)) {
    parsed = absl::InvalidArgumentError(
        "--max-rows, --max-columns and --max-field-bytes must be positive");
  }
  if (!parsed.ok()) {
    std::fprintf(stderr, "wentwrong import-csv: %s\n\n%s",
                 std::string(parsed.message()).c_str(), flags.Usage().c_str());
    return 2;
  }
  if (!categorical.empty()) {
    options.categorical_columns =
        absl::StrSplit(categorical, ',', absl::SkipWhitespace());
  }
  options.max_rows = static_cast<size_t>(max_rows);
  options.max_columns = static_cast<size_t>(max_columns);
  options.max_field_bytes = static_cast<size_t>(max_field_bytes);
  options.source = Source(args);
  if (!flags.was_set("name")) {
    options.name = std::filesystem::path(csv).stem().string();
  }

  std::ifstream in(csv, std::ios::binary);
  if (!in) return Fail(absl::StrCat(csv, ": cannot open"));
  absl::StatusOr<Dataset> dataset = ImportCsv(in, options);
  if (!dataset.ok()) {
    return Fail(absl::StrCat(csv, ": ", dataset.status().message()));
  }
  const absl::Status written = WriteDataset(*dataset, out);
  if (!written.ok()) return Fail(std::string(written.message()));
  size_t steps = 0;
  for (const Episode& e : dataset->episodes) steps += e.steps.size();
  std::printf(
      "wrote %s: %zu episodes, %zu steps, %d numeric and %d categorical "
      "columns, classes %s\n",
      out.c_str(), dataset->episodes.size(), steps,
      dataset->info.numeric_names_size(), dataset->info.categorical_size(),
      absl::StrJoin(dataset->info.classes(), ", ").c_str());
  return 0;
}

}  // namespace wentwrong::cli
