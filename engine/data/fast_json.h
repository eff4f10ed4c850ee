// A fast reader for the plain subset of protobuf's JSON mapping that data
// set files use, with protobuf's own parser as the authority: whenever the
// text strays from the subset (an error, an unknown field, a quoted number,
// an enum given as a number, null, a repeated key, ...), the caller falls
// back to protobuf's parser, which either accepts it or words the error.
#pragma once

#include "absl/strings/string_view.h"
#include "google/protobuf/message.h"

namespace wentwrong::data_internal {

// Parses `text` (one JSON object) into `message`, which must be empty, and
// returns true; or returns false, leaving `message` in an unspecified state,
// when the text needs protobuf's full parser. For every text it accepts, the
// result equals what google::protobuf::util::JsonStringToMessage makes of it.
bool FastParseJson(absl::string_view text, google::protobuf::Message* message);

}  // namespace wentwrong::data_internal
