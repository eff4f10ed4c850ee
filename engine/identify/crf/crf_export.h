// The CRF's attributes in CRFsuite's text format, so that our CRFs can be
// checked against CRFsuite on exactly the same binary features: one line
// per step, "label<TAB>attribute<TAB>attribute…" (each attribute's value is
// 1 and CRFsuite's ":1" is left out), and a blank line after each sequence.
#pragma once

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "engine/core/types.h"
#include "engine/identify/crf/crf_features.h"

namespace wentwrong::crf {

// Names of map's attributes, indexed by id: "bias"; an indicator's feature
// name; "<name>@<bin>" for a continuous feature's bins (bin 0 the lowest).
// Characters CRFsuite reads specially (':', '\\', whitespace) become '_'.
// feature_names has map.num_features() entries (missing ones are named
// "f<index>").
std::vector<std::string> AttributeNames(
    const AttributeMap& map, const std::vector<std::string>& feature_names);

// Appends `sequence` in CRFsuite's format to *out, labels named by
// `classes` and attributes by `names` (from AttributeNames).
// InvalidArgument naming the sequence for a wrong width or a label outside
// classes.
[[nodiscard]] absl::Status AppendCrfsuite(
    const AttributeMap& map, const std::vector<std::string>& names,
    const std::vector<std::string>& classes, const LabelledSequence& sequence,
    std::string* out);

}  // namespace wentwrong::crf
