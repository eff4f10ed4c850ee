#include "engine/identify/crf/crf_features.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"

namespace wentwrong::crf {
namespace {

// Interior quantile edges of `values` (sorted here): the value at each
// k/bins quantile, k = 1..bins-1, kept when it is above the minimum and the
// previous edge, so that no bin is empty on the training data.
std::vector<float> QuantileEdges(std::vector<float>& values, int bins) {
  std::sort(values.begin(), values.end());
  std::vector<float> edges;
  const size_t n = values.size();
  for (int k = 1; k < bins; ++k) {
    const float q = values[std::min(n - 1, n * k / bins)];
    if (q > values.front() && (edges.empty() || q > edges.back())) {
      edges.push_back(q);
    }
  }
  return edges;
}

// Every training value of column j, in order; InvalidArgument naming the
// sequence and step of a value that is not finite.
absl::Status GatherColumn(const std::vector<LabelledSequence>& sequences, int j,
                          std::vector<float>& values) {
  values.clear();
  for (const LabelledSequence& s : sequences) {
    for (Eigen::Index t = 0; t < s.x.rows(); ++t) {
      const float v = s.x(t, j);
      if (!std::isfinite(v)) {
        return absl::InvalidArgumentError(
            absl::StrCat("sequence \"", s.id, "\" step ", t, " feature ", j,
                         " is not finite"));
      }
      values.push_back(v);
    }
  }
  return absl::OkStatus();
}

bool IsIndicator(const std::vector<float>& values) {
  for (float v : values) {
    if (v != 0.0f && v != 1.0f) return false;
  }
  return true;
}

}  // namespace

absl::StatusOr<AttributeMap> AttributeMap::Fit(
    const std::vector<LabelledSequence>& sequences, int num_features,
    const BinningOptions& options) {
  if (options.bins < 2 || options.bins > 64) {
    return absl::InvalidArgumentError(
        absl::StrCat("bins must be in 2..64, got ", options.bins));
  }
  if (num_features < 0) {
    return absl::InvalidArgumentError("num_features must be >= 0");
  }
  size_t steps = 0;
  for (const LabelledSequence& s : sequences) {
    if (s.x.cols() != num_features) {
      return absl::InvalidArgumentError(
          absl::StrCat("sequence \"", s.id, "\" has ", s.x.cols(),
                       " feature columns, expected ", num_features));
    }
    steps += s.x.rows();
  }
  if (steps == 0) {
    return absl::InvalidArgumentError("no training steps to fit bins on");
  }
  AttributeMap map;
  std::vector<float> values;
  values.reserve(steps);
  for (int j = 0; j < num_features; ++j) {
    WW_RETURN_IF_ERROR(GatherColumn(sequences, j, values));
    if (IsIndicator(values)) {
      map.edge_counts_.push_back(kIndicator);
      continue;
    }
    std::vector<float> edges = QuantileEdges(values, options.bins);
    map.edge_counts_.push_back(static_cast<int32_t>(edges.size()));
    map.edges_.insert(map.edges_.end(), edges.begin(), edges.end());
  }
  map.Index();
  return map;
}

absl::StatusOr<AttributeMap> AttributeMap::FromBins(
    std::vector<int32_t> edge_counts, std::vector<float> edges) {
  size_t total = 0;
  for (size_t j = 0; j < edge_counts.size(); ++j) {
    const int32_t count = edge_counts[j];
    if (count < kIndicator) {
      return absl::InvalidArgumentError(absl::StrCat(
          "crf.bin_counts[", j, "] is ", count, "; must be >= -1"));
    }
    if (count <= 0) continue;
    if (total + count > edges.size()) break;
    for (int32_t k = 0; k < count; ++k) {
      const float e = edges[total + k];
      if (!std::isfinite(e) || (k > 0 && !(e > edges[total + k - 1]))) {
        return absl::InvalidArgumentError(
            absl::StrCat("crf.bin_edges of feature ", j,
                         " are not finite and strictly increasing"));
      }
    }
    total += count;
  }
  size_t needed = 0;
  for (int32_t count : edge_counts) needed += std::max(count, 0);
  if (needed != edges.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("crf.bin_edges has ", edges.size(),
                     " values but crf.bin_counts asks for ", needed));
  }
  AttributeMap map;
  map.edge_counts_ = std::move(edge_counts);
  map.edges_ = std::move(edges);
  map.Index();
  return map;
}

void AttributeMap::Index() {
  columns_.clear();
  int32_t next_attribute = 1;  // 0 is the bias
  int32_t next_edge = 0;
  for (int32_t count : edge_counts_) {
    columns_.push_back({next_attribute, next_edge, count});
    if (count == kIndicator) {
      next_attribute += 1;
    } else {
      next_attribute += count + 1;
      next_edge += count;
    }
  }
  num_attributes_ = next_attribute;
}

int AttributeMap::Extract(const float* x, int32_t* out) const {
  int n = 0;
  out[n++] = 0;
  const float* edges = edges_.data();
  for (size_t j = 0; j < columns_.size(); ++j) {
    const Column& c = columns_[j];
    const float v = x[j];
    if (c.edge_count == kIndicator) {
      if (v >= 0.5f) out[n++] = c.first_attribute;
      continue;
    }
    const float* begin = edges + c.edge_begin;
    // NaN compares false everywhere and lands in bin 0.
    const int bin = static_cast<int>(
        std::upper_bound(begin, begin + c.edge_count, v) - begin);
    out[n++] = c.first_attribute + bin;
  }
  return n;
}

absl::StatusOr<AttributeSequences> ExtractSequences(
    const AttributeMap& map, const std::vector<LabelledSequence>& sequences,
    int num_labels) {
  AttributeSequences data;
  data.num_labels = num_labels;
  data.num_attributes = map.num_attributes();
  data.seq_begin.push_back(0);
  data.step_begin.push_back(0);
  std::vector<int32_t> active(map.max_active());
  for (const LabelledSequence& s : sequences) {
    if (s.x.cols() != map.num_features() || s.x.rows() == 0 ||
        static_cast<size_t>(s.x.rows()) != s.y.size()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "sequence \"", s.id, "\" is ", s.x.rows(), " x ", s.x.cols(),
          " with ", s.y.size(), " labels; expected T >= 1 rows of ",
          map.num_features(), " features and T labels"));
    }
    for (Eigen::Index t = 0; t < s.x.rows(); ++t) {
      const int y = s.y[t];
      if (y < 0 || y >= num_labels) {
        return absl::InvalidArgumentError(
            absl::StrCat("sequence \"", s.id, "\" step ", t, " has label ", y,
                         "; labels must be in [0, ", num_labels, ")"));
      }
      if (data.attrs.size() + active.size() >
          static_cast<size_t>(std::numeric_limits<int32_t>::max())) {
        return absl::InvalidArgumentError(
            "training set too large: more than 2^31 active attributes");
      }
      const int n = map.Extract(s.x.row(t).data(), active.data());
      data.attrs.insert(data.attrs.end(), active.begin(), active.begin() + n);
      data.step_begin.push_back(static_cast<int32_t>(data.attrs.size()));
      data.labels.push_back(y);
    }
    data.seq_begin.push_back(static_cast<int32_t>(data.labels.size()));
    data.max_length = std::max(data.max_length, static_cast<int>(s.x.rows()));
  }
  return data;
}

}  // namespace wentwrong::crf
