// Line-oriented reading and protobuf JSON helpers shared by the data set
// reader and writer.
#pragma once

#include <cstddef>
#include <istream>
#include <string>
#include "absl/strings/string_view.h"

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "google/protobuf/message.h"

namespace wentwrong::data_internal {

// Reads `in` one line at a time without ever holding more than
// `max_line_bytes` of a line. Lines end with "\n" or "\r\n".
class LineReader {
 public:
  LineReader(std::istream& in, size_t max_line_bytes)
      : in_(in), max_line_bytes_(max_line_bytes) {}

  // Stores the next line (without its terminator) in *line and returns true,
  // or returns false at the end of the input. InvalidArgument naming the
  // line number when a line is longer than max_line_bytes; DataLoss on a read
  // error.
  [[nodiscard]] absl::StatusOr<bool> Next(std::string* line);

  // 1-based number of the line Next() returned last.
  int line_number() const { return line_number_; }

 private:
  std::istream& in_;
  const size_t max_line_bytes_;
  int line_number_ = 0;
};

// Parses protobuf's JSON mapping of `message` from `text` (clearing it
// first); unknown fields are an error. InvalidArgument whose message names
// the offending field. Plain text takes a fast path (fast_json.h); anything
// else goes through protobuf's own parser.
[[nodiscard]] absl::Status ParseJson(absl::string_view text,
                                     google::protobuf::Message* message);

// Prints `message` as one line of protobuf JSON with the .proto field names,
// map entries sorted by key (the same message always prints the same).
[[nodiscard]] absl::StatusOr<std::string> ToJson(
    const google::protobuf::Message& message);

// True for a non-empty string of [A-Za-z0-9_.-] that does not start with a
// dot and is at most kMaxIdBytes long: safe as a file name everywhere.
bool IsSafeFileName(absl::string_view name);
inline constexpr size_t kMaxIdBytes = 200;

// True when the line holds only spaces, tabs or carriage returns.
bool IsBlank(absl::string_view line);

}  // namespace wentwrong::data_internal
