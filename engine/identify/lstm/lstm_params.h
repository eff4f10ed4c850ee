// The parameters of the LSTM classifier: one LSTM layer in PyTorch's nn.LSTM
// layout followed by a linear layer (nn.Linear) and a softmax.
//
// All parameters live in one contiguous buffer so that the optimiser, the
// gradient clipping and the gradient reduction are plain loops over it;
// accessors map the groups onto it. Gate order in the 4H rows is i, f, g, o,
// as in PyTorch.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <string_view>
#include <vector>

namespace wentwrong::lstm {

template <typename S>
using MatrixRM =
    Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <typename S>
using MapMatrix = Eigen::Map<MatrixRM<S>>;
template <typename S>
using ConstMapMatrix = Eigen::Map<const MatrixRM<S>>;
template <typename S>
using MapVector = Eigen::Map<Eigen::Matrix<S, Eigen::Dynamic, 1>>;
template <typename S>
using ConstMapVector = Eigen::Map<const Eigen::Matrix<S, Eigen::Dynamic, 1>>;

// A buffer aligned for the widest vector unit, so that vectorised loops
// split their work the same way whatever the buffer (results do not depend
// on where a buffer happens to live).
template <typename S>
using AlignedVector = std::vector<S, Eigen::aligned_allocator<S>>;

// Sizes of the network: input features I, hidden units H, classes C.
struct LstmShape {
  int input = 0;
  int hidden = 0;
  int classes = 0;
  bool operator==(const LstmShape&) const = default;
};

// The parameter groups, in buffer order, with their PyTorch state-dict names
// (a module with members `lstm` = nn.LSTM and `linear` = nn.Linear).
enum class Group {
  kWeightIh,
  kWeightHh,
  kBiasIh,
  kBiasHh,
  kOutWeight,
  kOutBias
};
inline constexpr int kNumGroups = 6;
inline constexpr std::array<std::string_view, kNumGroups> kGroupNames = {
    "lstm.weight_ih_l0", "lstm.weight_hh_l0", "lstm.bias_ih_l0",
    "lstm.bias_hh_l0",   "linear.weight",     "linear.bias"};

// Rows and columns of a group (biases are one column).
inline std::array<int, 2> GroupDims(const LstmShape& s, Group g) {
  const int g4 = 4 * s.hidden;
  switch (g) {
    case Group::kWeightIh:
      return {g4, s.input};
    case Group::kWeightHh:
      return {g4, s.hidden};
    case Group::kBiasIh:
    case Group::kBiasHh:
      return {g4, 1};
    case Group::kOutWeight:
      return {s.classes, s.hidden};
    case Group::kOutBias:
      return {s.classes, 1};
  }
  return {0, 0};
}

// Offset of a group in the flat buffer.
inline size_t GroupOffset(const LstmShape& s, Group g) {
  size_t offset = 0;
  for (int k = 0; k < static_cast<int>(g); ++k) {
    const std::array<int, 2> d = GroupDims(s, static_cast<Group>(k));
    offset += static_cast<size_t>(d[0]) * d[1];
  }
  return offset;
}

// Number of scalars of all groups.
inline size_t ParamCount(const LstmShape& s) {
  return GroupOffset(s, Group::kOutBias) + static_cast<size_t>(s.classes);
}

// A flat buffer of every parameter (or of their gradients) with typed views.
template <typename S>
class LstmParams {
 public:
  LstmParams() = default;
  // Zero-filled parameters of `shape`.
  explicit LstmParams(const LstmShape& shape)
      : shape_(shape), data_(ParamCount(shape), S(0)) {}

  const LstmShape& shape() const { return shape_; }
  AlignedVector<S>& data() { return data_; }
  const AlignedVector<S>& data() const { return data_; }
  S* group(Group g) { return data_.data() + GroupOffset(shape_, g); }
  const S* group(Group g) const {
    return data_.data() + GroupOffset(shape_, g);
  }

  // 4H x I, 4H x H, C x H matrices and 4H, 4H, C vectors.
  MapMatrix<S> weight_ih() { return Mat(Group::kWeightIh); }
  MapMatrix<S> weight_hh() { return Mat(Group::kWeightHh); }
  MapMatrix<S> out_weight() { return Mat(Group::kOutWeight); }
  MapVector<S> bias_ih() { return Vec(Group::kBiasIh); }
  MapVector<S> bias_hh() { return Vec(Group::kBiasHh); }
  MapVector<S> out_bias() { return Vec(Group::kOutBias); }
  ConstMapMatrix<S> weight_ih() const { return Mat(Group::kWeightIh); }
  ConstMapMatrix<S> weight_hh() const { return Mat(Group::kWeightHh); }
  ConstMapMatrix<S> out_weight() const { return Mat(Group::kOutWeight); }
  ConstMapVector<S> bias_ih() const { return Vec(Group::kBiasIh); }
  ConstMapVector<S> bias_hh() const { return Vec(Group::kBiasHh); }
  ConstMapVector<S> out_bias() const { return Vec(Group::kOutBias); }

 private:
  MapMatrix<S> Mat(Group g) {
    const std::array<int, 2> d = GroupDims(shape_, g);
    return MapMatrix<S>(group(g), d[0], d[1]);
  }
  ConstMapMatrix<S> Mat(Group g) const {
    const std::array<int, 2> d = GroupDims(shape_, g);
    return ConstMapMatrix<S>(group(g), d[0], d[1]);
  }
  MapVector<S> Vec(Group g) {
    return MapVector<S>(group(g), GroupDims(shape_, g)[0]);
  }
  ConstMapVector<S> Vec(Group g) const {
    return ConstMapVector<S>(group(g), GroupDims(shape_, g)[0]);
  }

  LstmShape shape_;
  AlignedVector<S> data_;
};

}  // namespace wentwrong::lstm
