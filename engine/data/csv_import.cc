#include "engine/data/csv_import.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "engine/core/status_macros.h"
#include "engine/core/types.h"
#include "engine/data/json_lines.h"

namespace wentwrong {
namespace {

constexpr int kEof = std::char_traits<char>::eof();

absl::Status LineError(int line, absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat("line ", line, ": ", what));
}

// RFC 4180 records from a stream, one at a time.
class CsvReader {
 public:
  CsvReader(std::istream& in, const CsvImportOptions& options)
      : buf_(in.rdbuf()), options_(options) {}

  // Reads the next record into *fields; false at the end of the input.
  // Blank lines are skipped.
  absl::StatusOr<bool> Next(std::vector<std::string>* fields);
  // Line on which the last record began.
  int record_line() const { return record_line_; }

 private:
  absl::Status ReadQuoted(std::string* field);
  // Drops a UTF-8 byte order mark at the start of the input.
  absl::Status SkipByteOrderMark();
  absl::Status Append(std::string* field, int c) {
    if (field->size() >= options_.max_field_bytes) {
      return LineError(
          line_, absl::StrCat("field longer than ", options_.max_field_bytes,
                              " bytes (max_field_bytes)"));
    }
    field->push_back(static_cast<char>(c));
    return absl::OkStatus();
  }

  std::streambuf* buf_;
  const CsvImportOptions& options_;
  int line_ = 1;
  int record_line_ = 0;
};

absl::StatusOr<bool> CsvReader::Next(std::vector<std::string>* fields) {
  fields->clear();
  if (buf_ == nullptr) return false;
  if (line_ == 1 && record_line_ == 0) WW_RETURN_IF_ERROR(SkipByteOrderMark());
  for (int c = buf_->sgetc();; c = buf_->sgetc()) {
    if (c == kEof) return false;
    if (c != '\n' && c != '\r') break;
    buf_->sbumpc();
    if (c == '\r' && buf_->sgetc() == '\n') buf_->sbumpc();
    ++line_;
  }
  record_line_ = line_;
  std::string field;
  while (true) {
    field.clear();
    int c = buf_->sbumpc();
    if (c == '"') {
      WW_RETURN_IF_ERROR(ReadQuoted(&field));
      c = buf_->sbumpc();
      if (c != ',' && c != '\n' && c != '\r' && c != kEof) {
        return LineError(line_, "unexpected character after a closing quote");
      }
    } else {
      for (; c != ',' && c != '\n' && c != '\r' && c != kEof;
           c = buf_->sbumpc()) {
        WW_RETURN_IF_ERROR(Append(&field, c));
      }
    }
    if (fields->size() >= options_.max_columns) {
      return LineError(record_line_,
                       absl::StrCat("more than ", options_.max_columns,
                                    " columns (max_columns)"));
    }
    fields->push_back(field);
    if (c == ',') continue;
    if (c == '\r' && buf_->sgetc() == '\n') buf_->sbumpc();
    if (c != kEof) ++line_;
    return true;
  }
}

absl::Status CsvReader::SkipByteOrderMark() {
  constexpr unsigned char kBom[] = {0xEF, 0xBB, 0xBF};
  int matched = 0;
  while (matched < 3 && buf_->sgetc() == kBom[matched]) {
    buf_->sbumpc();
    ++matched;
  }
  if (matched == 3) return absl::OkStatus();
  for (int i = matched - 1; i >= 0; --i) {
    if (buf_->sputbackc(static_cast<char>(kBom[i])) == kEof) {
      return absl::InvalidArgumentError("line 1: cannot re-read the input");
    }
  }
  return absl::OkStatus();
}

absl::Status CsvReader::ReadQuoted(std::string* field) {
  const int opened = line_;
  while (true) {
    const int c = buf_->sbumpc();
    if (c == kEof) {
      return LineError(opened, "quoted field is not closed");
    }
    if (c == '"') {
      if (buf_->sgetc() != '"') return absl::OkStatus();
      buf_->sbumpc();
    } else if (c == '\n') {
      ++line_;
    }
    WW_RETURN_IF_ERROR(Append(field, c));
  }
}

// Where each column goes.
struct Columns {
  std::vector<std::string> names;
  int episode = -1;
  int time = -1;
  int label = -1;  // the row or the episode label column
  std::vector<int> numeric;
  std::vector<int> categorical;
};

absl::StatusOr<int> FindColumn(const std::vector<std::string>& names,
                               const std::string& name,
                               absl::string_view flag) {
  for (size_t i = 0; i < names.size(); ++i) {
    if (names[i] == name) return static_cast<int>(i);
  }
  return LineError(
      1, absl::StrCat("missing column \"", name, "\" (", flag,
                      "); the header has: ", absl::StrJoin(names, ", ")));
}

// The header's names, trimmed; each must be non-empty and unique.
absl::StatusOr<std::vector<std::string>> HeaderNames(
    const std::vector<std::string>& header) {
  std::vector<std::string> names;
  absl::flat_hash_set<std::string> seen;
  for (size_t i = 0; i < header.size(); ++i) {
    std::string name(absl::StripAsciiWhitespace(header[i]));
    if (name.empty()) {
      return LineError(1, absl::StrCat("column ", i + 1, " has no name"));
    }
    if (!seen.insert(name).second) {
      return LineError(1, absl::StrCat("column \"", name, "\" appears twice"));
    }
    names.push_back(std::move(name));
  }
  return names;
}

absl::StatusOr<Columns> ResolveColumns(const std::vector<std::string>& header,
                                       const CsvImportOptions& options) {
  Columns columns;
  WW_ASSIGN_OR_RETURN(columns.names, HeaderNames(header));
  const bool by_episode = !options.episode_label_column.empty();
  WW_ASSIGN_OR_RETURN(
      columns.episode,
      FindColumn(columns.names, options.episode_column, "episode column"));
  WW_ASSIGN_OR_RETURN(
      columns.time,
      FindColumn(columns.names, options.time_column, "time column"));
  WW_ASSIGN_OR_RETURN(
      columns.label,
      FindColumn(
          columns.names,
          by_episode ? options.episode_label_column : options.label_column,
          by_episode ? "episode label column" : "label column"));
  absl::flat_hash_set<int> roles = {columns.episode, columns.time,
                                    columns.label};
  if (roles.size() != 3) {
    return LineError(1, "the episode, time and label columns must differ");
  }
  for (const std::string& name : options.categorical_columns) {
    WW_ASSIGN_OR_RETURN(int index,
                        FindColumn(columns.names, name, "categorical column"));
    if (!roles.insert(index).second) {
      return LineError(1, absl::StrCat("column \"", name,
                                       "\" is listed as categorical but has "
                                       "another role or is listed twice"));
    }
  }
  for (int i = 0; i < static_cast<int>(columns.names.size()); ++i) {
    if (roles.contains(i) && i != columns.episode && i != columns.time &&
        i != columns.label) {
      columns.categorical.push_back(i);
    } else if (!roles.contains(i)) {
      columns.numeric.push_back(i);
    }
  }
  if (columns.numeric.empty() && columns.categorical.empty()) {
    return LineError(1, "no feature columns besides episode, time and label");
  }
  return columns;
}

struct Row {
  int line = 0;
  double t = 0;
  std::string label;
  std::vector<double> numeric;
  std::vector<std::string> categorical;
};

struct RawEpisode {
  std::string key;  // the episode column's value
  std::vector<Row> rows;
};

struct RawTable {
  Columns columns;
  std::vector<RawEpisode> episodes;
  std::set<std::string> labels;
  std::vector<std::set<std::string>> categories;  // per categorical column
};

absl::StatusOr<double> ParseNumber(const std::string& text, int line,
                                   const std::string& column) {
  double value = 0;
  if (!absl::SimpleAtod(text, &value)) {
    return LineError(line, absl::StrCat("column \"", column, "\": \"", text,
                                        "\" is not a number"));
  }
  if (!std::isfinite(value)) {
    return LineError(line, absl::StrCat("column \"", column, "\": \"", text,
                                        "\" is not a finite number"));
  }
  return value;
}

absl::StatusOr<Row> ParseRow(const std::vector<std::string>& fields, int line,
                             RawTable& table) {
  const Columns& columns = table.columns;
  Row row;
  row.line = line;
  WW_ASSIGN_OR_RETURN(row.t, ParseNumber(fields[columns.time], line,
                                         columns.names[columns.time]));
  row.label = std::string(absl::StripAsciiWhitespace(fields[columns.label]));
  if (row.label.empty()) {
    return LineError(line,
                     absl::StrCat("column \"", columns.names[columns.label],
                                  "\": empty label"));
  }
  row.numeric.reserve(columns.numeric.size());
  for (int c : columns.numeric) {
    WW_ASSIGN_OR_RETURN(row.numeric.emplace_back(),
                        ParseNumber(fields[c], line, columns.names[c]));
  }
  for (size_t k = 0; k < columns.categorical.size(); ++k) {
    row.categorical.emplace_back(
        absl::StripAsciiWhitespace(fields[columns.categorical[k]]));
    if (row.categorical.back().empty()) {
      return LineError(
          line, absl::StrCat("column \"", columns.names[columns.categorical[k]],
                             "\": empty category"));
    }
    table.categories[k].insert(row.categorical.back());
  }
  return row;
}

absl::Status AddRow(const std::vector<std::string>& fields, int line,
                    bool episode_labels, RawTable& table,
                    absl::flat_hash_map<std::string, int>& index) {
  // First: every field below is read by its header column's index.
  if (fields.size() != table.columns.names.size()) {
    return LineError(line, absl::StrCat("ragged row: ", fields.size(),
                                        " fields, the header has ",
                                        table.columns.names.size()));
  }
  const std::string key(
      absl::StripAsciiWhitespace(fields[table.columns.episode]));
  if (key.empty()) {
    return LineError(
        line,
        absl::StrCat("column \"", table.columns.names[table.columns.episode],
                     "\": empty episode value"));
  }
  WW_ASSIGN_OR_RETURN(Row row, ParseRow(fields, line, table));
  const auto [it, inserted] =
      index.emplace(key, static_cast<int>(table.episodes.size()));
  if (inserted) table.episodes.push_back(RawEpisode{key, {}});
  RawEpisode& episode = table.episodes[it->second];
  if (episode_labels && !episode.rows.empty() &&
      episode.rows.front().label != row.label) {
    return LineError(
        line,
        absl::StrCat("column \"", table.columns.names[table.columns.label],
                     "\": episode \"", key, "\" has label \"", row.label,
                     "\" here but \"", episode.rows.front().label,
                     "\" on line ", episode.rows.front().line));
  }
  table.labels.insert(row.label);
  episode.rows.push_back(std::move(row));
  return absl::OkStatus();
}

absl::StatusOr<RawTable> ReadTable(std::istream& in,
                                   const CsvImportOptions& options) {
  CsvReader reader(in, options);
  std::vector<std::string> fields;
  WW_ASSIGN_OR_RETURN(bool has_header, reader.Next(&fields));
  if (!has_header) {
    return absl::InvalidArgumentError("empty file: no header line");
  }
  RawTable table;
  WW_ASSIGN_OR_RETURN(table.columns, ResolveColumns(fields, options));
  table.categories.resize(table.columns.categorical.size());
  absl::flat_hash_map<std::string, int> index;
  size_t rows = 0;
  while (true) {
    WW_ASSIGN_OR_RETURN(bool more, reader.Next(&fields));
    if (!more) break;
    if (++rows > options.max_rows) {
      return LineError(
          reader.record_line(),
          absl::StrCat("more than ", options.max_rows, " rows (max_rows)"));
    }
    WW_RETURN_IF_ERROR(AddRow(fields, reader.record_line(),
                              !options.episode_label_column.empty(), table,
                              index));
  }
  if (rows == 0) return absl::InvalidArgumentError("no data rows");
  return table;
}

v1::DatasetInfo BuildInfo(const RawTable& table,
                          const CsvImportOptions& options) {
  v1::DatasetInfo info;
  info.set_name(options.name);
  info.set_observation_kind(kGenericKind);
  info.set_source(options.source);
  info.add_classes(options.safe_label);
  for (const std::string& label : table.labels) {
    if (label != options.safe_label) info.add_classes(label);
  }
  for (int c : table.columns.numeric) {
    info.add_numeric_names(table.columns.names[c]);
  }
  for (size_t k = 0; k < table.columns.categorical.size(); ++k) {
    v1::CategoricalColumn* column = info.add_categorical();
    column->set_name(table.columns.names[table.columns.categorical[k]]);
    for (const std::string& v : table.categories[k]) column->add_values(v);
  }
  return info;
}

// The episode column's value made a safe, unique file name.
std::string UniqueId(const std::string& key,
                     absl::flat_hash_set<std::string>& used) {
  std::string base;
  for (char c : key.substr(0, data_internal::kMaxIdBytes - 8)) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                    (c >= '0' && c <= '9') || c == '_' || c == '.' || c == '-';
    base.push_back(ok ? c : '_');
  }
  if (base.front() == '.') base.front() = '_';
  std::string id = base;
  for (int n = 2; !used.insert(id).second; ++n) id = absl::StrCat(base, "-", n);
  return id;
}

v1::EpisodeStep MakeStep(const Row& row, const v1::DatasetInfo& info) {
  v1::EpisodeStep step;
  step.set_label(row.label);
  v1::Observation* obs = step.mutable_observation();
  obs->set_t(row.t);
  auto* numeric = obs->mutable_generic()->mutable_numeric();
  for (int k = 0; k < info.numeric_names_size(); ++k) {
    (*numeric)[info.numeric_names(k)] = row.numeric[k];
  }
  auto* categorical = obs->mutable_generic()->mutable_categorical();
  for (int k = 0; k < info.categorical_size(); ++k) {
    (*categorical)[info.categorical(k).name()] = row.categorical[k];
  }
  return step;
}

absl::StatusOr<Episode> BuildEpisode(RawEpisode& raw,
                                     const v1::DatasetInfo& info,
                                     const CsvImportOptions& options,
                                     absl::flat_hash_set<std::string>& used) {
  std::stable_sort(raw.rows.begin(), raw.rows.end(),
                   [](const Row& a, const Row& b) { return a.t < b.t; });
  Episode episode;
  std::vector<int> counts(info.classes_size(), 0);
  for (size_t i = 0; i < raw.rows.size(); ++i) {
    const Row& row = raw.rows[i];
    if (i > 0 && row.t == raw.rows[i - 1].t) {
      return LineError(row.line, absl::StrCat("episode \"", raw.key,
                                              "\" has two rows "
                                              "at time ",
                                              row.t, " (the other on line ",
                                              raw.rows[i - 1].line, ")"));
    }
    episode.steps.push_back(MakeStep(row, info));
    const int label = ClassIndex(info, row.label);
    ++counts[label];
    if (label != kSafeClass && !episode.info.has_onset_step()) {
      episode.info.set_onset_step(static_cast<int>(i));
      episode.info.set_onset_t(row.t);
    }
  }
  int cause = kSafeClass;
  for (int c = 1; c < static_cast<int>(counts.size()); ++c) {
    if (counts[c] > counts[cause] || (cause == kSafeClass && counts[c] > 0)) {
      cause = c;
    }
  }
  episode.info.set_id(UniqueId(raw.key, used));
  if (episode.info.id() != raw.key) {
    episode.info.set_note(absl::StrCat("episode column value: ", raw.key));
  }
  episode.info.set_scenario(options.scenario);
  episode.info.set_cause(info.classes(cause));
  episode.info.set_steps(static_cast<uint32_t>(episode.steps.size()));
  return episode;
}

}  // namespace

absl::StatusOr<Dataset> ImportCsv(std::istream& in,
                                  const CsvImportOptions& options) {
  if (options.episode_column.empty() || options.time_column.empty()) {
    return absl::InvalidArgumentError(
        "CSV import needs an episode column and a time column");
  }
  if (options.label_column.empty() == options.episode_label_column.empty()) {
    return absl::InvalidArgumentError(
        "CSV import needs exactly one of a label column and an episode label "
        "column");
  }
  if (options.safe_label.empty()) {
    return absl::InvalidArgumentError("the safe label is empty");
  }
  WW_ASSIGN_OR_RETURN(RawTable table, ReadTable(in, options));
  Dataset dataset;
  dataset.info = BuildInfo(table, options);
  WW_RETURN_IF_ERROR(ValidateDatasetInfo(dataset.info));
  absl::flat_hash_set<std::string> used;
  for (RawEpisode& raw : table.episodes) {
    WW_ASSIGN_OR_RETURN(Episode episode,
                        BuildEpisode(raw, dataset.info, options, used));
    raw.rows.clear();
    raw.rows.shrink_to_fit();
    WW_RETURN_IF_ERROR(ValidateEpisode(
        dataset.info, episode, absl::StrCat("episode \"", raw.key, "\"")));
    dataset.episodes.push_back(std::move(episode));
  }
  return dataset;
}

}  // namespace wentwrong
