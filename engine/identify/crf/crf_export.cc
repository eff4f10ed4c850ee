#include "engine/identify/crf/crf_export.h"

#include "absl/strings/str_cat.h"

namespace wentwrong::crf {
namespace {

std::string Clean(std::string name) {
  for (char& c : name) {
    if (c == ':' || c == '\\' || c == ' ' || c == '\t' || c == '\n' ||
        c == '\r') {
      c = '_';
    }
  }
  return name;
}

}  // namespace

std::vector<std::string> AttributeNames(
    const AttributeMap& map, const std::vector<std::string>& feature_names) {
  std::vector<std::string> names(map.num_attributes());
  names[0] = "bias";
  int next = 1;
  for (int j = 0; j < map.num_features(); ++j) {
    const std::string base = Clean(j < static_cast<int>(feature_names.size())
                                       ? feature_names[j]
                                       : absl::StrCat("f", j));
    const int32_t count = map.edge_counts()[j];
    if (count == AttributeMap::kIndicator) {
      names[next++] = base;
      continue;
    }
    for (int b = 0; b <= count; ++b) names[next++] = absl::StrCat(base, "@", b);
  }
  return names;
}

absl::Status AppendCrfsuite(const AttributeMap& map,
                            const std::vector<std::string>& names,
                            const std::vector<std::string>& classes,
                            const LabelledSequence& sequence,
                            std::string* out) {
  if (sequence.x.cols() != map.num_features() ||
      static_cast<size_t>(sequence.x.rows()) != sequence.y.size() ||
      names.size() != static_cast<size_t>(map.num_attributes())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "sequence \"", sequence.id, "\" is ", sequence.x.rows(), " x ",
        sequence.x.cols(), " with ", sequence.y.size(), " labels; expected ",
        map.num_features(), " features and one label per row"));
  }
  std::vector<int32_t> active(map.max_active());
  for (Eigen::Index t = 0; t < sequence.x.rows(); ++t) {
    const int y = sequence.y[t];
    if (y < 0 || y >= static_cast<int>(classes.size())) {
      return absl::InvalidArgumentError(
          absl::StrCat("sequence \"", sequence.id, "\" step ", t, " has label ",
                       y, " outside the ", classes.size(), " classes"));
    }
    absl::StrAppend(out, Clean(classes[y]));
    const int n = map.Extract(sequence.x.row(t).data(), active.data());
    for (int k = 0; k < n; ++k) absl::StrAppend(out, "\t", names[active[k]]);
    absl::StrAppend(out, "\n");
  }
  absl::StrAppend(out, "\n");
  return absl::OkStatus();
}

}  // namespace wentwrong::crf
