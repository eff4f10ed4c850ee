// Fuzz target: a CSV file through ImportCsv, with the columns episode,
// time and label (a row label), and "phase" read as a category.
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include "engine/data/csv_import.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const wentwrong::CsvImportOptions options = [] {
    wentwrong::CsvImportOptions o;
    o.episode_column = "episode";
    o.time_column = "time";
    o.label_column = "label";
    o.categorical_columns = {"phase"};
    o.max_rows = 10'000;
    o.max_columns = 256;
    o.max_field_bytes = 4'096;
    return o;
  }();
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  (void)wentwrong::ImportCsv(in, options);
  return 0;
}
