// The CRF's observation attributes: a feature vector x_t becomes a small set
// of active binary attributes, so that every state feature function of the
// paper, f(y_t, x_t) = [y_t = k] * [attribute a is active in x_t], is a pair
// (a, k) with weight state[a][k].
//
// Attribute 0 is the bias, active at every step. After it, each feature
// column in order contributes its attributes:
//   - an indicator column (every training value exactly 0 or 1) has one
//     attribute, active when x >= 0.5;
//   - a continuous column has quantile bins fitted on the training steps:
//     e distinct interior edges give e + 1 attributes, exactly one of which
//     is active (the bin holding x: the number of edges <= x).
// So a step has at most 1 + num_features active attributes.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/core/types.h"

namespace wentwrong::crf {

struct BinningOptions {
  // Quantile bins per continuous feature (2..64). Default 6.
  int bins = 6;
};

class AttributeMap {
 public:
  // Marks an indicator column in edge_counts().
  static constexpr int32_t kIndicator = -1;

  // Fits the bins on every step of `sequences` (each with num_features
  // columns). InvalidArgument if there is no step, a row has the wrong width,
  // a value is not finite, or options are out of range.
  [[nodiscard]] static absl::StatusOr<AttributeMap> Fit(
      const std::vector<LabelledSequence>& sequences, int num_features,
      const BinningOptions& options = {});

  // Rebuilds a fitted map from edge_counts() and edges() (as stored in a
  // bundle). InvalidArgument naming `what` (the bundle's parameter names)
  // when a count is below kIndicator, counts and edges disagree, or the
  // edges of a column are not finite and strictly increasing.
  [[nodiscard]] static absl::StatusOr<AttributeMap> FromBins(
      std::vector<int32_t> edge_counts, std::vector<float> edges);

  int num_features() const { return static_cast<int>(columns_.size()); }
  int num_attributes() const { return num_attributes_; }
  // An upper bound on the active attributes of one step.
  int max_active() const { return num_features() + 1; }

  // Writes the ids of the active attributes of x (num_features() floats) to
  // out[0..max_active()) in increasing order; returns how many.
  int Extract(const float* x, int32_t* out) const;

  // Per column: kIndicator, or the number of interior bin edges (>= 0).
  const std::vector<int32_t>& edge_counts() const { return edge_counts_; }
  // Every continuous column's edges, concatenated in column order.
  const std::vector<float>& edges() const { return edges_; }

 private:
  struct Column {
    int32_t first_attribute;
    int32_t edge_begin;  // into edges_
    int32_t edge_count;  // kIndicator for an indicator
  };
  AttributeMap() = default;
  void Index();

  std::vector<int32_t> edge_counts_;
  std::vector<float> edges_;
  std::vector<Column> columns_;
  int num_attributes_ = 1;
};

// A whole training set in contiguous arrays (CSR): the active attributes of
// every step of every sequence, extracted once so that the trainers' inner
// loops touch nothing but these arrays and the weights.
struct AttributeSequences {
  int num_labels = 0;
  int num_attributes = 0;
  int max_length = 0;               // longest sequence
  std::vector<int32_t> seq_begin;   // S + 1 step offsets
  std::vector<int32_t> step_begin;  // N + 1 offsets into attrs
  std::vector<int32_t> attrs;       // active attribute ids, step by step
  std::vector<int32_t> labels;      // N gold labels

  int num_sequences() const { return static_cast<int>(seq_begin.size()) - 1; }
  int num_steps() const { return static_cast<int>(labels.size()); }
};

// Extracts the attributes of every sequence with `map`. InvalidArgument if a
// sequence has the wrong width, no steps, a label count other than its row
// count, or a label outside [0, num_labels), or when the set has more than
// 2^31 - 1 active attributes in all.
[[nodiscard]] absl::StatusOr<AttributeSequences> ExtractSequences(
    const AttributeMap& map, const std::vector<LabelledSequence>& sequences,
    int num_labels);

}  // namespace wentwrong::crf
