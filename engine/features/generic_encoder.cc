// "generic/v1": named numeric and categorical values (CSV data sets).
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "engine/core/quote.h"
#include "engine/core/status_macros.h"
#include "engine/features/layouts.h"

namespace wentwrong::features_internal {
namespace {

constexpr auto kCont = v1::FeatureSpec::KIND_CONTINUOUS;
constexpr auto kInd = v1::FeatureSpec::KIND_INDICATOR;

struct NumericSlot {
  std::string source;
  int index;
  double mean;
  double inverse_scale;
};

class GenericEncoder final : public FeatureEncoder {
 public:
  GenericEncoder(v1::FeatureSchema schema, std::vector<NumericSlot> numeric,
                 std::vector<CategoricalSlot> categorical)
      : schema_(std::move(schema)),
        numeric_(std::move(numeric)),
        categorical_(std::move(categorical)) {}

  int size() const override { return schema_.features_size(); }
  const v1::FeatureSchema& schema() const override { return schema_; }
  std::unique_ptr<EncoderState> NewState() const override;

  // Encodes one observation; state-free apart from the caller's time check.
  absl::Status Encode(const v1::GenericObservation& g, float* out) const {
    for (const NumericSlot& slot : numeric_) {
      WW_ASSIGN_OR_RETURN(const double value, NumericValue(g, slot.source));
      out[slot.index] =
          static_cast<float>((value - slot.mean) * slot.inverse_scale);
    }
    for (const CategoricalSlot& slot : categorical_) {
      WW_RETURN_IF_ERROR(EncodeCategory(g, slot, out));
    }
    return absl::OkStatus();
  }

 private:
  const v1::FeatureSchema schema_;
  const std::vector<NumericSlot> numeric_;
  const std::vector<CategoricalSlot> categorical_;
};

}  // namespace

absl::StatusOr<double> NumericValue(const v1::GenericObservation& g,
                                    const std::string& source) {
  const auto it = g.numeric().find(source);
  if (it == g.numeric().end()) {
    return absl::InvalidArgumentError(
        absl::StrCat("observation.generic.numeric has no value \"", source,
                     "\" (the model's features need it)"));
  }
  if (!std::isfinite(it->second)) {
    return absl::InvalidArgumentError(
        absl::StrCat("observation.generic.numeric[\"", source, "\"] is ",
                     it->second, "; it must be finite"));
  }
  return it->second;
}

absl::Status EncodeCategory(const v1::GenericObservation& g,
                            const CategoricalSlot& slot, float* out) {
  const auto it = g.categorical().find(slot.source);
  if (it == g.categorical().end()) {
    return absl::InvalidArgumentError(
        absl::StrCat("observation.generic.categorical has no value \"",
                     slot.source, "\" (the model's features need it)"));
  }
  bool found = false;
  for (const auto& [value, index] : slot.categories) {
    const bool match = value == it->second;
    out[index] = match ? 1.0f : 0.0f;
    found |= match;
  }
  if (found) return absl::OkStatus();
  std::vector<std::string> known;
  for (const auto& c : slot.categories) known.push_back(c.first);
  return absl::InvalidArgumentError(absl::StrCat(
      "observation.generic.categorical[\"", slot.source, "\"] is ",
      QuoteClient(it->second), ", not a category the model knows (",
      absl::StrJoin(known, ", "), ")"));
}

absl::Status CheckTime(const v1::Observation& observation, bool started,
                       double last_t, absl::string_view encoder) {
  if (!observation.has_generic()) {
    return absl::InvalidArgumentError(
        absl::StrCat("observation.generic is missing (the model's encoder is ",
                     encoder, ")"));
  }
  if (!std::isfinite(observation.t()) ||
      (started && !(observation.t() > last_t))) {
    return absl::InvalidArgumentError(
        absl::StrCat("observation.t ", observation.t(),
                     " must be finite and after the previous step's ", last_t));
  }
  return absl::OkStatus();
}

namespace {

class GenericState final : public EncoderState {
 public:
  explicit GenericState(const GenericEncoder& encoder) : encoder_(encoder) {}
  absl::Status Encode(const v1::Observation& observation, float* out) override {
    WW_RETURN_IF_ERROR(
        CheckTime(observation, started_, last_t_, kGenericEncoder));
    WW_RETURN_IF_ERROR(encoder_.Encode(observation.generic(), out));
    last_t_ = observation.t();
    started_ = true;
    return absl::OkStatus();
  }

 private:
  const GenericEncoder& encoder_;
  bool started_ = false;
  double last_t_ = 0;
};

std::unique_ptr<EncoderState> GenericEncoder::NewState() const {
  return std::make_unique<GenericState>(*this);
}

absl::Status Mismatch(int i, const v1::FeatureSpec& spec,
                      absl::string_view why) {
  return absl::InvalidArgumentError(
      absl::StrCat("schema feature ", i, " \"", spec.name(), "\": ", why, " (",
                   kGenericEncoder,
                   " names a continuous feature after "
                   "its source column and an indicator \"source=category\" "
                   "in group source)"));
}

}  // namespace

std::vector<v1::FeatureSpec> GenericFeatures(const v1::DatasetInfo& info) {
  std::vector<v1::FeatureSpec> specs;
  for (const std::string& name : info.numeric_names()) {
    v1::FeatureSpec& spec = specs.emplace_back();
    spec.set_name(name);
    spec.set_kind(kCont);
    spec.set_scale(1.0);
    spec.set_source(name);
  }
  for (const v1::CategoricalColumn& column : info.categorical()) {
    for (const std::string& value : column.values()) {
      v1::FeatureSpec& spec = specs.emplace_back();
      spec.set_name(absl::StrCat(column.name(), "=", value));
      spec.set_kind(kInd);
      spec.set_group(column.name());
      spec.set_source(column.name());
      spec.set_category(value);
    }
  }
  return specs;
}

absl::StatusOr<std::unique_ptr<FeatureEncoder>> NewGenericEncoder(
    const v1::FeatureSchema& schema) {
  if (schema.features().empty()) {
    return absl::InvalidArgumentError("schema has no features");
  }
  std::vector<NumericSlot> numeric;
  std::vector<CategoricalSlot> categorical;
  absl::flat_hash_map<std::string, int> slot_of_source;
  absl::flat_hash_set<std::string> names;
  for (int i = 0; i < schema.features_size(); ++i) {
    const v1::FeatureSpec& spec = schema.features(i);
    if (spec.source().empty()) return Mismatch(i, spec, "no source column");
    if (!names.insert(spec.name()).second) {
      return Mismatch(i, spec, "the name repeats");
    }
    if (spec.kind() == kCont) {
      if (spec.name() != spec.source() || !spec.group().empty()) {
        return Mismatch(i, spec, "continuous feature not named as its source");
      }
      WW_RETURN_IF_ERROR(CheckScaling(spec, i));
      if (!slot_of_source.emplace(spec.source(), -1).second) {
        return Mismatch(i, spec, "source column used twice");
      }
      numeric.push_back({spec.source(), i, spec.mean(), 1.0 / spec.scale()});
    } else if (spec.kind() == kInd) {
      if (spec.group() != spec.source() ||
          spec.name() != absl::StrCat(spec.source(), "=", spec.category())) {
        return Mismatch(i, spec, "indicator not named source=category");
      }
      const auto [it, inserted] = slot_of_source.emplace(
          spec.source(), static_cast<int>(categorical.size()));
      if (inserted) categorical.push_back({spec.source(), {}});
      if (it->second < 0) return Mismatch(i, spec, "source column used twice");
      categorical[it->second].categories.emplace_back(spec.category(), i);
    } else {
      return Mismatch(i, spec, "kind is unspecified");
    }
  }
  return std::unique_ptr<FeatureEncoder>(std::make_unique<GenericEncoder>(
      schema, std::move(numeric), std::move(categorical)));
}

}  // namespace wentwrong::features_internal
