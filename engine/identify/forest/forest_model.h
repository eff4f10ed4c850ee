// The forest engine's trees: a random forest of binary decision trees over
// the encoder's features, flattened into arrays that serving walks without
// OpenCV (docs/engines.md, "Forest").
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::forest {

// Every tree's nodes in one array; node i is a leaf when var[i] < 0.
// An inner node sends x to left[i] when x[var[i]] <= threshold[i], else to
// right[i]; a leaf votes for leaf_class[i]. Immutable once built; safe for
// concurrent use.
struct ForestModel {
  int num_features = 0;
  int num_classes = 0;
  std::vector<int32_t> roots;  // one per tree
  std::vector<int32_t> var;
  std::vector<float> threshold;
  std::vector<int32_t> left;
  std::vector<int32_t> right;
  std::vector<int32_t> leaf_class;

  int num_trees() const { return static_cast<int>(roots.size()); }
  int num_nodes() const { return static_cast<int>(var.size()); }

  // Writes the share of the trees voting for each class to
  // probs[0..num_classes): votes / trees. Costs O(trees x depth).
  void Predict(const float* x, float* probs) const;
};

// The same trees laid out for serving's walk: the nodes of each tree in
// depth-first order, a left child right after its parent, each node 12
// bytes holding all a visit reads (the split's feature and threshold, the
// right child; a leaf's class), so that a walk goes forward through memory
// and touches one cache line per visit instead of one per array of
// ForestModel. Predict gives exactly ForestModel::Predict's
// probabilities (the same votes added in the same order). Immutable; safe
// for concurrent use.
class PackedForest {
 public:
  // `forest` must pass CheckForest.
  explicit PackedForest(const ForestModel& forest);
  void Predict(const float* x, float* probs) const;

 private:
  struct Node {
    int32_t var;      // < 0: a leaf
    float threshold;  // x[var] <= threshold: the next node; else `next`
    int32_t next;     // the right child; a leaf's class
  };
  std::vector<Node> nodes_;
  std::vector<int32_t> roots_;
  int num_classes_ = 0;
  float inverse_ = 0;
};

// InvalidArgument naming the array and node unless: the arrays have one
// entry per node, every root and child is a node, every inner node splits
// on a feature in [0, num_features) at a finite threshold, every leaf's
// class is in [0, num_classes), and the trees are disjoint trees (no node
// is reached twice, so every walk ends).
[[nodiscard]] absl::Status CheckForest(const ForestModel& forest);

// Writes the forest as bundle parameters (see docs/engines.md).
void WriteForest(const ForestModel& forest, v1::ModelBundle* bundle);

// Reads and checks the forest of a bundle with `num_features` features and
// `num_classes` classes; InvalidArgument naming the parameter otherwise.
[[nodiscard]] absl::StatusOr<ForestModel> ReadForest(
    const v1::ModelBundle& bundle, int num_features, int num_classes);

}  // namespace wentwrong::forest
