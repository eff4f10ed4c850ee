// wentwrong import-csv: turns a CSV time series into a data set folder.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "clients/cli/commands.h"
#include "common/flags.h"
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
    const bool plain = args[i].find_first_of(" \t'\"\\") == std::string::npos;
    kept.push_back(plain ? args[i] : absl::StrCat("'", args[i], "'"));
  }
  return absl::StrCat("wentwrong import-csv ", absl::StrJoin(kept, " "));
}

int Fail(const std::string& message) {
  std::fprintf(stderr, "wentwrong import-csv: %s\n", message.c_str());
  return 1;
}

// The command's settings, filled from the flags.
struct Settings {
  CsvImportOptions options;
  std::string csv, out, categorical;
  int64_t max_rows = static_cast<int64_t>(CsvImportOptions().max_rows);
  int64_t max_columns = static_cast<int64_t>(CsvImportOptions().max_columns);
  int64_t max_field_bytes =
      static_cast<int64_t>(CsvImportOptions().max_field_bytes);
};

void AddFlags(Settings& s, FlagSet& flags) {
  CsvImportOptions& o = s.options;
  flags.AddString("csv", &s.csv, "the CSV file, with a header line");
  flags.AddString("out", &s.out, "folder to write the data set to");
  flags.AddString("episode-column", &o.episode_column,
                  "column naming each row's episode");
  flags.AddString("time-column", &o.time_column,
                  "column with the step time in seconds");
  flags.AddString("label-column", &o.label_column,
                  "column with each row's label");
  flags.AddString("episode-label-column", &o.episode_label_column,
                  "column with the episode's label, the same on all its rows; "
                  "every step of the episode gets it");
  flags.AddString("categorical", &s.categorical,
                  "comma-separated columns read as categories; every other "
                  "column is numeric");
  flags.AddString("safe-label", &o.safe_label,
                  "the label of safe steps (class 0)");
  flags.AddString("name", &o.name,
                  "data set name (dataset.json); default: the CSV file's stem");
  flags.AddString("scenario", &o.scenario,
                  "scenario written for every episode (manifest.jsonl)");
  flags.AddInt("max-rows", &s.max_rows, "most data rows accepted");
  flags.AddInt("max-columns", &s.max_columns, "most columns accepted");
  flags.AddInt("max-field-bytes", &s.max_field_bytes,
               "longest field accepted, bytes");
  for (const char* name : {"csv", "out", "episode-column", "time-column"}) {
    flags.Require(name);
  }
}

// Checks what the flag parser cannot and completes the options.
absl::Status Finish(const Args& args, const FlagSet& flags, Settings& s) {
  CsvImportOptions& o = s.options;
  if (o.label_column.empty() == o.episode_label_column.empty()) {
    return absl::InvalidArgumentError(
        "give exactly one of --label-column and --episode-label-column");
  }
  if (s.max_rows < 1 || s.max_columns < 1 || s.max_field_bytes < 1) {
    return absl::InvalidArgumentError(
        "--max-rows, --max-columns and --max-field-bytes must be positive");
  }
  for (absl::string_view name :
       absl::StrSplit(s.categorical, ',', absl::SkipWhitespace())) {
    o.categorical_columns.emplace_back(absl::StripAsciiWhitespace(name));
  }
  o.max_rows = static_cast<size_t>(s.max_rows);
  o.max_columns = static_cast<size_t>(s.max_columns);
  o.max_field_bytes = static_cast<size_t>(s.max_field_bytes);
  o.source = Source(args);
  if (!flags.was_set("name")) {
    o.name = std::filesystem::path(s.csv).stem().string();
  }
  return absl::OkStatus();
}

}  // namespace

int RunImportCsv(const Args& args) {
  Settings s;
  FlagSet flags(kUsage);
  AddFlags(s, flags);
  absl::Status parsed = flags.Parse(args);
  if (flags.help_requested()) {
    std::printf("%s", flags.Usage().c_str());
    return 0;
  }
  if (parsed.ok()) parsed = Finish(args, flags, s);
  if (!parsed.ok()) {
    std::fprintf(stderr, "wentwrong import-csv: %s\n\n%s",
                 std::string(parsed.message()).c_str(), flags.Usage().c_str());
    return 2;
  }
  std::ifstream in(s.csv, std::ios::binary);
  if (!in) return Fail(absl::StrCat(s.csv, ": cannot open"));
  absl::StatusOr<Dataset> dataset = ImportCsv(in, s.options);
  if (!dataset.ok()) {
    return Fail(absl::StrCat(s.csv, ": ", dataset.status().message()));
  }
  const absl::Status written = WriteDataset(*dataset, s.out);
  if (!written.ok()) return Fail(std::string(written.message()));
  size_t steps = 0;
  for (const Episode& e : dataset->episodes) steps += e.steps.size();
  std::printf(
      "wrote %s: %zu episodes, %zu steps, %d numeric and %d categorical "
      "columns, classes %s\n",
      s.out.c_str(), dataset->episodes.size(), steps,
      dataset->info.numeric_names_size(), dataset->info.categorical_size(),
      absl::StrJoin(dataset->info.classes(), ", ").c_str());
  return 0;
}

}  // namespace wentwrong::cli
