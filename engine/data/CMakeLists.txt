# The data set folder (dataset.json, manifest.jsonl, episodes/*.jsonl) and
# CSV import.
add_library(wentwrong_data
  dataset.cc
  validate.cc
  json_lines.cc
  fast_json.cc
  csv_import.cc
  raw_stream.cc)
target_link_libraries(wentwrong_data
  PUBLIC wentwrong_proto wentwrong_core absl::status absl::statusor Threads::Threads
  PRIVATE absl::strings absl::str_format absl::flat_hash_map absl::flat_hash_set)
