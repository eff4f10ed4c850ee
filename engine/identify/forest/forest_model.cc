#include "engine/identify/forest/forest_model.h"

#include <cmath>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"

namespace wentwrong::forest {
namespace {

constexpr char kRoots[] = "roots";
constexpr char kVar[] = "node_var";
constexpr char kThreshold[] = "node_threshold";
constexpr char kLeft[] = "node_left";
constexpr char kRight[] = "node_right";
constexpr char kClass[] = "node_class";

// Indices are stored as floats, exact below 2^24.
constexpr float kMaxIndex = 16777216.0f;

v1::Tensor ToTensor(const std::vector<int32_t>& v) {
  v1::Tensor t;
  t.add_shape(static_cast<int64_t>(v.size()));
  for (int32_t x : v) t.add_values(static_cast<float>(x));
  return t;
}

v1::Tensor ToTensor(const std::vector<float>& v) {
  v1::Tensor t;
  t.add_shape(static_cast<int64_t>(v.size()));
  for (float x : v) t.add_values(x);
  return t;
}

absl::StatusOr<const v1::Tensor*> Find(const v1::ModelBundle& bundle,
                                       const char* name) {
  auto it = bundle.parameters().find(name);
  if (it == bundle.parameters().end()) {
    return absl::InvalidArgumentError(
        absl::StrCat("forest bundle: parameter \"", name, "\" is missing"));
  }
  const v1::Tensor& t = it->second;
  if (t.shape_size() != 1 || t.shape(0) != t.values_size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "forest bundle: parameter \"", name, "\" is not a vector"));
  }
  return &t;
}

absl::StatusOr<std::vector<int32_t>> ReadIndices(const v1::ModelBundle& bundle,
                                                 const char* name) {
  absl::StatusOr<const v1::Tensor*> t = Find(bundle, name);
  if (!t.ok()) return t.status();
  std::vector<int32_t> out;
  out.reserve(static_cast<size_t>((*t)->values_size()));
  for (int i = 0; i < (*t)->values_size(); ++i) {
    const float v = (*t)->values(i);
    if (!(v >= -1 && v < kMaxIndex) || v != std::floor(v)) {
      return absl::InvalidArgumentError(
          absl::StrCat("forest bundle: parameter \"", name, "\"[", i, "] is ",
                       v, ", not an index"));
    }
    out.push_back(static_cast<int32_t>(v));
  }
  return out;
}

absl::Status Bad(const char* array, int node, const std::string& why) {
  return absl::InvalidArgumentError(absl::StrCat(
      "forest bundle: parameter \"", array, "\"[", node, "] ", why));
}

}  // namespace

void ForestModel::Predict(const float* x, float* probs) const {
  for (int k = 0; k < num_classes; ++k) probs[k] = 0;
  for (int32_t node : roots) {
    while (var[node] >= 0) {
      node = x[var[node]] <= threshold[node] ? left[node] : right[node];
    }
    probs[leaf_class[node]] += 1;
  }
  const float inverse = roots.empty() ? 0.0f : 1.0f / num_trees();
  for (int k = 0; k < num_classes; ++k) probs[k] *= inverse;
}

PackedForest::PackedForest(const ForestModel& forest)
    : num_classes_(forest.num_classes),
      inverse_(forest.roots.empty() ? 0.0f : 1.0f / forest.num_trees()) {
  nodes_.reserve(forest.var.size());
  std::vector<std::pair<int32_t, int32_t>> stack;  // (node, parent's slot)
  for (int32_t root : forest.roots) {
    roots_.push_back(static_cast<int32_t>(nodes_.size()));
    stack.assign(1, {root, -1});
    while (!stack.empty()) {
      const auto [node, parent] = stack.back();
      stack.pop_back();
      const int32_t slot = static_cast<int32_t>(nodes_.size());
      if (parent >= 0) nodes_[parent].next = slot;  // a right child
      const bool leaf = forest.var[node] < 0;
      nodes_.push_back({leaf ? -1 : forest.var[node], forest.threshold[node],
                        leaf ? forest.leaf_class[node] : 0});
      if (!leaf) {
        // The left child is visited first and so comes next; the right
        // child's slot is written into this node when it is reached.
        stack.push_back({forest.right[node], slot});
        stack.push_back({forest.left[node], -1});
      }
    }
  }
}

void PackedForest::Predict(const float* x, float* probs) const {
  for (int k = 0; k < num_classes_; ++k) probs[k] = 0;
  const Node* nodes = nodes_.data();
  for (int32_t i : roots_) {
    while (nodes[i].var >= 0) {
      i = x[nodes[i].var] <= nodes[i].threshold ? i + 1 : nodes[i].next;
    }
    probs[nodes[i].next] += 1;
  }
  for (int k = 0; k < num_classes_; ++k) probs[k] *= inverse_;
}

absl::Status CheckForest(const ForestModel& f) {
  const int n = f.num_nodes();
  if (f.roots.empty()) return Bad(kRoots, 0, "missing: the forest has no tree");
  if (static_cast<int>(f.threshold.size()) != n ||
      static_cast<int>(f.left.size()) != n ||
      static_cast<int>(f.right.size()) != n ||
      static_cast<int>(f.leaf_class.size()) != n) {
    return absl::InvalidArgumentError(
        absl::StrCat("forest bundle: the node arrays differ in length (", kVar,
                     " has ", n, ")"));
  }
  std::vector<char> reached(static_cast<size_t>(n), 0);
  std::vector<int32_t> stack;
  for (int tree = 0; tree < f.num_trees(); ++tree) {
    if (f.roots[tree] < 0 || f.roots[tree] >= n) {
      return Bad(kRoots, tree, "is not a node");
    }
    stack.assign(1, f.roots[tree]);
    while (!stack.empty()) {
      const int32_t i = stack.back();
      stack.pop_back();
      if (reached[i]) return Bad(kVar, i, "is reached twice: not a tree");
      reached[i] = 1;
      if (f.var[i] < 0) {
        if (f.leaf_class[i] < 0 || f.leaf_class[i] >= f.num_classes) {
          return Bad(
              kClass, i,
              absl::StrCat("is not one of the ", f.num_classes, " classes"));
        }
        continue;
      }
      if (f.var[i] >= f.num_features) {
        return Bad(
            kVar, i,
            absl::StrCat("is not one of the ", f.num_features, " features"));
      }
      if (!std::isfinite(f.threshold[i])) {
        return Bad(kThreshold, i, "is not finite");
      }
      for (int32_t child : {f.left[i], f.right[i]}) {
        if (child < 0 || child >= n) {
          return Bad(child == f.left[i] ? kLeft : kRight, i, "is not a node");
        }
        stack.push_back(child);
      }
    }
  }
  return absl::OkStatus();
}

void WriteForest(const ForestModel& f, v1::ModelBundle* bundle) {
  auto& p = *bundle->mutable_parameters();
  p[kRoots] = ToTensor(f.roots);
  p[kVar] = ToTensor(f.var);
  p[kThreshold] = ToTensor(f.threshold);
  p[kLeft] = ToTensor(f.left);
  p[kRight] = ToTensor(f.right);
  p[kClass] = ToTensor(f.leaf_class);
}

absl::StatusOr<ForestModel> ReadForest(const v1::ModelBundle& bundle,
                                       int num_features, int num_classes) {
  ForestModel f;
  f.num_features = num_features;
  f.num_classes = num_classes;
  absl::StatusOr<std::vector<int32_t>> v = ReadIndices(bundle, kRoots);
  if (!v.ok()) return v.status();
  f.roots = std::move(*v);
  for (auto [name, out] :
       {std::pair{kVar, &f.var}, std::pair{kLeft, &f.left},
        std::pair{kRight, &f.right}, std::pair{kClass, &f.leaf_class}}) {
    v = ReadIndices(bundle, name);
    if (!v.ok()) return v.status();
    *out = std::move(*v);
  }
  absl::StatusOr<const v1::Tensor*> t = Find(bundle, kThreshold);
  if (!t.ok()) return t.status();
  f.threshold.assign((*t)->values().begin(), (*t)->values().end());
  if (absl::Status s = CheckForest(f); !s.ok()) return s;
  return f;
}

}  // namespace wentwrong::forest
