// The encoders behind FeatureEncoder::Create, one per schema.encoder name.
#pragma once

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "engine/features/encoder.h"
#include "wentwrong/v1/dataset.pb.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::features_internal {

inline constexpr char kManipulationEncoder[] = "manipulation/v1";
inline constexpr char kGenericEncoder[] = "generic/v1";
inline constexpr char kGenericV2Encoder[] = "generic/v2";
// The longest trailing window generic/v2 accepts, steps: it bounds the ring
// buffer a session keeps per numeric column (8 bytes a step).
inline constexpr int kMaxWindow = 1000;

// The features "manipulation/v1" produces, in order, unscaled (mean 0,
// scale 1). See docs/features.md.
std::vector<v1::FeatureSpec> ManipulationFeatures();

// The features "generic/v1" produces for `info`: one continuous feature per
// numeric column, then one indicator per categorical value, in info's order;
// unscaled.
std::vector<v1::FeatureSpec> GenericFeatures(const v1::DatasetInfo& info);

// The features "generic/v2" produces for `info` with trailing windows
// `windows` (each in [2, kMaxWindow], distinct), unscaled: per numeric
// column c, c (value), c.diff, then per window k c.mean@k, c.std@k, c.min@k,
// c.max@k, c.slope@k; then "elapsed"; then the indicators as generic/v1.
// See docs/features.md.
std::vector<v1::FeatureSpec> GenericV2Features(const v1::DatasetInfo& info,
                                               const std::vector<int>& windows);

// One categorical column of a generic encoder: its indicators, by category.
struct CategoricalSlot {
  std::string source;
  std::vector<std::pair<std::string, int>> categories;  // value, index
};

// The value of numeric column `source`; InvalidArgument naming it when it
// is missing or not finite.
absl::StatusOr<double> NumericValue(const v1::GenericObservation& g,
                                    const std::string& source);
// Writes the one-hot indicators of `slot`; InvalidArgument naming the column
// for a missing value or a category the slot does not know.
absl::Status EncodeCategory(const v1::GenericObservation& g,
                            const CategoricalSlot& slot, float* out);
// InvalidArgument unless `observation` is generic and its t finite and, once
// `started`, after `last_t`; `encoder` is named in the message.
absl::Status CheckTime(const v1::Observation& observation, bool started,
                       double last_t, absl::string_view encoder);

// Encoders for a schema whose encoder field is already known to match.
// InvalidArgument when the features do not match what the encoder produces.
absl::StatusOr<std::unique_ptr<FeatureEncoder>> NewManipulationEncoder(
    const v1::FeatureSchema& schema);
absl::StatusOr<std::unique_ptr<FeatureEncoder>> NewGenericEncoder(
    const v1::FeatureSchema& schema);
absl::StatusOr<std::unique_ptr<FeatureEncoder>> NewGenericV2Encoder(
    const v1::FeatureSchema& schema);

// Checks the scaling of continuous feature `index`: finite mean, finite
// scale > 0.
absl::Status CheckScaling(const v1::FeatureSpec& spec, int index);

}  // namespace wentwrong::features_internal
