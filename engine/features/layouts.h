// The encoders behind FeatureEncoder::Create, one per schema.encoder name.
#pragma once

#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/features/encoder.h"
#include "wentwrong/v1/dataset.pb.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::features_internal {

inline constexpr char kManipulationEncoder[] = "manipulation/v1";
inline constexpr char kGenericEncoder[] = "generic/v1";

// The features "manipulation/v1" produces, in order, unscaled (mean 0,
// scale 1). See docs/features.md.
std::vector<v1::FeatureSpec> ManipulationFeatures();

// The features "generic/v1" produces for `info`: one continuous feature per
// numeric column, then one indicator per categorical value, in info's order;
// unscaled.
std::vector<v1::FeatureSpec> GenericFeatures(const v1::DatasetInfo& info);

// Encoders for a schema whose encoder field is already known to match.
// InvalidArgument when the features do not match what the encoder produces.
absl::StatusOr<std::unique_ptr<FeatureEncoder>> NewManipulationEncoder(
    const v1::FeatureSchema& schema);
absl::StatusOr<std::unique_ptr<FeatureEncoder>> NewGenericEncoder(
    const v1::FeatureSchema& schema);

// Checks the scaling of continuous feature `index`: finite mean, finite
// scale > 0.
absl::Status CheckScaling(const v1::FeatureSpec& spec, int index);

}  // namespace wentwrong::features_internal
