// "generic/v2": generic/v1's values plus first differences, trailing-window
// statistics per numeric column and the time since the episode began, all
// computed online in O(1) per step (docs/features.md, "generic/v2").
#include <algorithm>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/features/layouts.h"

namespace wentwrong::features_internal {
namespace {

constexpr auto kCont = v1::FeatureSpec::KIND_CONTINUOUS;
constexpr auto kInd = v1::FeatureSpec::KIND_INDICATOR;

// The per-window statistics, in their order within a window's block.
constexpr const char* kWindowStats[] = {"mean", "std", "min", "max", "slope"};
constexpr int kStatsPerWindow = 5;
constexpr char kElapsed[] = "elapsed";

v1::FeatureSpec Continuous(std::string name, const std::string& source,
                           const std::string& statistic, int window) {
  v1::FeatureSpec spec;
  spec.set_name(std::move(name));
  spec.set_kind(kCont);
  spec.set_scale(1.0);
  spec.set_source(source);
  spec.set_statistic(statistic);
  spec.set_window(static_cast<uint32_t>(window));
  return spec;
}

// Where a numeric column's features start and how they are scaled.
struct ColumnSlot {
  std::string source;
  int index;  // of its "value" feature; the others follow
};

// The encoder's layout, recovered from (and checked against) a schema.
struct Layout {
  std::vector<ColumnSlot> columns;
  std::vector<int> windows;
  int elapsed_index = -1;
  std::vector<CategoricalSlot> categorical;
  // mean and 1/scale of every feature (indicators: 0 and 1).
  std::vector<double> mean, inverse_scale;
};

class GenericV2Encoder final : public FeatureEncoder {
 public:
  GenericV2Encoder(v1::FeatureSchema schema, Layout layout)
      : schema_(std::move(schema)), layout_(std::move(layout)) {
    max_window_ =
        *std::max_element(layout_.windows.begin(), layout_.windows.end());
  }

  int size() const override { return schema_.features_size(); }
  const v1::FeatureSchema& schema() const override { return schema_; }
  std::unique_ptr<EncoderState> NewState() const override;

  const Layout& layout() const { return layout_; }
  int max_window() const { return max_window_; }

 private:
  const v1::FeatureSchema schema_;
  const Layout layout_;
  int max_window_ = 0;
};

// Running sums of one column over one trailing window, of the values less
// the column's first value in the episode (which keeps the sums small):
// sum, sum of squares, and sum of j * value with j = 0 for the oldest step
// in the window.
struct WindowSums {
  double sum = 0, sum_sq = 0, sum_jx = 0;
};

class GenericV2State final : public EncoderState {
 public:
  explicit GenericV2State(const GenericV2Encoder& encoder)
      : layout_(encoder.layout()),
        columns_(layout_.columns.size()),
        values_(layout_.columns.size()) {
    for (Column& c : columns_) {
      c.ring.assign(static_cast<size_t>(encoder.max_window()), 0.0);
      c.sums.assign(layout_.windows.size(), WindowSums{});
    }
  }

  absl::Status Encode(const v1::Observation& observation, float* out) override {
    WW_RETURN_IF_ERROR(
        CheckTime(observation, steps_ > 0, last_t_, kGenericV2Encoder));
    const v1::GenericObservation& g = observation.generic();
    // Everything is read and checked before the state changes.
    for (size_t c = 0; c < layout_.columns.size(); ++c) {
      WW_ASSIGN_OR_RETURN(values_[c],
                          NumericValue(g, layout_.columns[c].source));
    }
    for (const CategoricalSlot& slot : layout_.categorical) {
      WW_RETURN_IF_ERROR(EncodeCategory(g, slot, out));
    }
    if (steps_ == 0) first_t_ = observation.t();
    for (size_t c = 0; c < columns_.size(); ++c) {
      Push(c, values_[c], out);
    }
    Put(layout_.elapsed_index, observation.t() - first_t_, out);
    last_t_ = observation.t();
    ++steps_;
    return absl::OkStatus();
  }

 private:
  struct Column {
    std::vector<double> ring;      // the last max_window values, raw
    std::vector<WindowSums> sums;  // per window
    double first = 0;              // the episode's first value
    double previous = 0;
  };

  void Put(int index, double raw, float* out) const {
    out[index] = static_cast<float>((raw - layout_.mean[index]) *
                                    layout_.inverse_scale[index]);
  }

  // Adds `x` to column c's window sums and ring, writes its features.
  void Push(size_t c, double x, float* out) {
    Column& col = columns_[c];
    if (steps_ == 0) {
      col.first = x;
      col.previous = x;
    }
    const int ring_size = static_cast<int>(col.ring.size());
    const double v = x - col.first;
    const int base = layout_.columns[c].index;
    Put(base, x, out);
    Put(base + 1, x - col.previous, out);
    // The value that leaves a window of k is the one k steps back; the ring
    // still holds it because k <= ring_size and x is written last.
    for (size_t w = 0; w < layout_.windows.size(); ++w) {
      const int k = layout_.windows[w];
      WindowSums& s = col.sums[w];
      const int n_before = static_cast<int>(std::min<int64_t>(steps_, k));
      if (n_before == k) {
        const double old =
            col.ring[static_cast<size_t>((steps_ - k) % ring_size)];
        // Dropping the oldest shifts every j down by one.
        s.sum_jx -= s.sum - old;
        s.sum -= old;
        s.sum_sq -= old * old;
      }
      const int n = n_before == k ? k : n_before + 1;
      s.sum_jx += static_cast<double>(n - 1) * v;
      s.sum += v;
      s.sum_sq += v * v;
    }
    col.ring[static_cast<size_t>(steps_ % ring_size)] = v;
    col.previous = x;
    for (size_t w = 0; w < layout_.windows.size(); ++w) {
      const int k = layout_.windows[w];
      const WindowSums& s = col.sums[w];
      const int n = static_cast<int>(std::min<int64_t>(steps_ + 1, k));
      const double mean = s.sum / n;
      const double var = std::max(0.0, s.sum_sq / n - mean * mean);
      double lo = v, hi = v;
      for (int back = 1; back < n; ++back) {
        const double y =
            col.ring[static_cast<size_t>((steps_ - back) % ring_size)];
        lo = std::min(lo, y);
        hi = std::max(hi, y);
      }
      // Least-squares slope per step over j = 0 .. n-1.
      const double j_sum = 0.5 * n * (n - 1);
      const double j_sq = (n - 1.0) * n * (2.0 * n - 1.0) / 6.0;
      const double denominator = n * j_sq - j_sum * j_sum;
      const double slope =
          denominator > 0 ? (n * s.sum_jx - j_sum * s.sum) / denominator : 0;
      const int at = base + 2 + static_cast<int>(w) * kStatsPerWindow;
      Put(at, col.first + mean, out);
      Put(at + 1, std::sqrt(var), out);
      Put(at + 2, col.first + lo, out);
      Put(at + 3, col.first + hi, out);
      Put(at + 4, slope, out);
    }
  }

  const Layout& layout_;
  std::vector<Column> columns_;
  std::vector<double> values_;  // this step's raw values, per column
  int64_t steps_ = 0;
  double first_t_ = 0;
  double last_t_ = 0;
};

std::unique_ptr<EncoderState> GenericV2Encoder::NewState() const {
  return std::make_unique<GenericV2State>(*this);
}

absl::Status Mismatch(int i, const v1::FeatureSpec& spec,
                      absl::string_view why) {
  return absl::InvalidArgumentError(absl::StrCat(
      "schema feature ", i, " \"", spec.name(), "\": ", why, " (",
      kGenericV2Encoder, " makes the features of docs/features.md)"));
}

absl::Status CheckWindows(const std::vector<int>& windows) {
  if (windows.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(kGenericV2Encoder, " needs at least one window"));
  }
  absl::flat_hash_set<int> seen;
  for (int k : windows) {
    if (k < 2 || k > kMaxWindow) {
      return absl::InvalidArgumentError(
          absl::StrCat(kGenericV2Encoder, " window ", k, " is outside [2, ",
                       kMaxWindow, "]"));
    }
    if (!seen.insert(k).second) {
      return absl::InvalidArgumentError(
          absl::StrCat(kGenericV2Encoder, " window ", k, " is named twice"));
    }
  }
  return absl::OkStatus();
}

// The data set info and windows a generic/v2 schema was made for.
absl::StatusOr<std::pair<v1::DatasetInfo, std::vector<int>>> InfoOfSchema(
    const v1::FeatureSchema& schema) {
  v1::DatasetInfo info;
  std::vector<int> windows;
  absl::flat_hash_map<std::string, int> column_of_group;
  for (int i = 0; i < schema.features_size(); ++i) {
    const v1::FeatureSpec& spec = schema.features(i);
    if (spec.kind() == kCont && spec.statistic() == "value") {
      info.add_numeric_names(spec.source());
    } else if (spec.kind() == kCont && info.numeric_names_size() == 1 &&
               spec.statistic() == kWindowStats[0]) {
      windows.push_back(static_cast<int>(spec.window()));
    } else if (spec.kind() == kInd) {
      auto [it, inserted] =
          column_of_group.emplace(spec.source(), info.categorical_size());
      if (inserted) info.add_categorical()->set_name(spec.source());
      info.mutable_categorical(it->second)->add_values(spec.category());
    }
  }
  if (info.numeric_names().empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(kGenericV2Encoder, " schema has no numeric column"));
  }
  WW_RETURN_IF_ERROR(CheckWindows(windows));
  return std::make_pair(std::move(info), std::move(windows));
}

}  // namespace

std::vector<v1::FeatureSpec> GenericV2Features(
    const v1::DatasetInfo& info, const std::vector<int>& windows) {
  std::vector<v1::FeatureSpec> specs;
  for (const std::string& c : info.numeric_names()) {
    specs.push_back(Continuous(c, c, "value", 0));
    specs.push_back(Continuous(absl::StrCat(c, ".diff"), c, "diff", 0));
    for (int k : windows) {
      for (const char* stat : kWindowStats) {
        specs.push_back(
            Continuous(absl::StrCat(c, ".", stat, "@", k), c, stat, k));
      }
    }
  }
  specs.push_back(Continuous(kElapsed, "", kElapsed, 0));
  // The indicators, as generic/v1 makes them.
  for (v1::FeatureSpec& spec : GenericFeatures(info)) {
    if (spec.kind() == kInd) specs.push_back(std::move(spec));
  }
  return specs;
}

absl::StatusOr<std::unique_ptr<FeatureEncoder>> NewGenericV2Encoder(
    const v1::FeatureSchema& schema) {
  WW_ASSIGN_OR_RETURN(auto info_windows, InfoOfSchema(schema));
  const auto& [info, windows] = info_windows;
  const std::vector<v1::FeatureSpec> want = GenericV2Features(info, windows);
  if (static_cast<int>(want.size()) != schema.features_size()) {
    return absl::InvalidArgumentError(
        absl::StrCat(kGenericV2Encoder, " schema has ", schema.features_size(),
                     " features; its columns and windows make ", want.size()));
  }
  Layout layout;
  layout.windows = windows;
  absl::flat_hash_set<std::string> names;
  absl::flat_hash_map<std::string, int> slot_of_group;
  for (int i = 0; i < schema.features_size(); ++i) {
    const v1::FeatureSpec& spec = schema.features(i);
    const v1::FeatureSpec& w = want[static_cast<size_t>(i)];
    if (spec.name() != w.name() || spec.kind() != w.kind() ||
        spec.source() != w.source() || spec.group() != w.group() ||
        spec.category() != w.category() || spec.statistic() != w.statistic() ||
        spec.window() != w.window()) {
      return Mismatch(i, spec, absl::StrCat("expected \"", w.name(), "\""));
    }
    if (!names.insert(spec.name()).second) {
      return Mismatch(i, spec, "the name repeats");
    }
    if (spec.kind() == kCont) {
      WW_RETURN_IF_ERROR(CheckScaling(spec, i));
      layout.mean.push_back(spec.mean());
      layout.inverse_scale.push_back(1.0 / spec.scale());
      if (spec.statistic() == "value") {
        layout.columns.push_back({spec.source(), i});
      } else if (spec.statistic() == kElapsed) {
        layout.elapsed_index = i;
      }
    } else {
      layout.mean.push_back(0);
      layout.inverse_scale.push_back(1);
      auto [it, inserted] = slot_of_group.emplace(
          spec.source(), static_cast<int>(layout.categorical.size()));
      if (inserted) layout.categorical.push_back({spec.source(), {}});
      layout.categorical[it->second].categories.emplace_back(spec.category(),
                                                             i);
    }
  }
  return std::unique_ptr<FeatureEncoder>(
      std::make_unique<GenericV2Encoder>(schema, std::move(layout)));
}

}  // namespace wentwrong::features_internal
