// Shared value types of the dataflow core.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

namespace wentwrong {

// One episode's feature vectors: row t is x_t. Row-major so that a step's
// features are contiguous.
using FeatureMatrix =
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Per-step class indices into a model's class list; class 0 is safe.
using Labels = std::vector<int>;

inline constexpr int kSafeClass = 0;

// An encoded episode with its gold labels (y.size() == x.rows()).
struct LabelledSequence {
  std::string id;
  FeatureMatrix x;
  Labels y;
};

}  // namespace wentwrong
