// CSV import: any numeric time series becomes a generic data set
// (docs/dataset.md, "CSV import").
#pragma once

#include <cstddef>
#include <istream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/data/dataset.h"

namespace wentwrong {

struct CsvImportOptions {
  // Column whose value names the episode a row belongs to. Required.
  std::string episode_column;
  // Column holding the step time, a number (seconds). Required.
  std::string time_column;
  // Exactly one of the two label columns must be set. label_column: each
  // row's own label. episode_label_column: one label per episode, given on
  // every row of it (rows must agree); every step of the episode carries it.
  std::string label_column;
  std::string episode_label_column;
  // Columns read as categories (GenericObservation.categorical); every other
  // column is numeric. Default: none.
  std::vector<std::string> categorical_columns;
  // The safe class; it is class 0 whether or not a row carries it.
  std::string safe_label = "SAFE";
  // DatasetInfo.name, EpisodeInfo.scenario and DatasetInfo.source.
  std::string name = "csv";
  std::string scenario = "csv";
  std::string source;
  // Most data rows accepted (the header excluded).
  size_t max_rows = 5'000'000;
  // Most columns accepted.
  size_t max_columns = 4'096;
  // Longest field accepted, bytes.
  size_t max_field_bytes = 64 << 10;
};

// Reads a CSV (RFC 4180: a header line, comma-separated fields, fields
// optionally in double quotes with "" for a quote and commas or line breaks
// inside) and builds a validated generic data set: episodes in order of first
// appearance, rows sorted by time within each episode, classes the safe label
// first and then the other labels sorted, numeric columns and categorical
// columns in CSV order (categorical values sorted). Each episode's cause is
// its non-safe label with most steps (ties: the one that comes first in the
// class list), its onset the first non-safe step. Episode ids are the
// episode column's values with characters outside [A-Za-z0-9_.-] replaced by
// '_' (made unique with a "-2", "-3" suffix; the original value goes to the
// note). InvalidArgument naming the line and column for an empty file, a
// missing or repeated column, a ragged row, a non-numeric or non-finite
// value in a numeric column, an empty episode or label value, two rows of an
// episode with the same time, disagreeing episode labels, an unclosed quote
// or a limit exceeded.
[[nodiscard]] absl::StatusOr<Dataset> ImportCsv(
    std::istream& in, const CsvImportOptions& options);

}  // namespace wentwrong
