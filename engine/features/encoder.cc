#include "engine/features/encoder.h"

#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/features/layouts.h"

namespace wentwrong {
namespace features_internal {

absl::Status CheckScaling(const v1::FeatureSpec& spec, int index) {
  if (std::isfinite(spec.mean()) && std::isfinite(spec.scale()) &&
      spec.scale() > 0) {
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(
      absl::StrCat("schema feature ", index, " \"", spec.name(), "\" has mean ",
                   spec.mean(), " and scale ", spec.scale(),
                   "; both must be finite and the scale positive"));
}

}  // namespace features_internal

namespace {

using features_internal::kGenericEncoder;
using features_internal::kGenericV2Encoder;
using features_internal::kManipulationEncoder;

// The unscaled schema for `info`'s observation kind.
absl::StatusOr<v1::FeatureSchema> UnscaledSchema(
    const v1::DatasetInfo& info, const FitSchemaOptions& options) {
  v1::FeatureSchema schema;
  std::vector<v1::FeatureSpec> specs;
  if (info.observation_kind() == kManipulationKind) {
    schema.set_encoder(kManipulationEncoder);
    specs = features_internal::ManipulationFeatures();
  } else if (info.observation_kind() == kGenericKind) {
    if (options.generic_encoder == kGenericEncoder) {
      schema.set_encoder(kGenericEncoder);
      specs = features_internal::GenericFeatures(info);
    } else if (options.generic_encoder == kGenericV2Encoder) {
      schema.set_encoder(kGenericV2Encoder);
      specs = features_internal::GenericV2Features(info, options.windows);
    } else {
      return absl::InvalidArgumentError(absl::StrCat(
          "FitSchema: generic_encoder \"", options.generic_encoder,
          "\" is neither ", kGenericEncoder, " nor ", kGenericV2Encoder));
    }
  } else {
    return absl::InvalidArgumentError(absl::StrCat(
        "no encoder for observation_kind \"", info.observation_kind(), "\""));
  }
  for (v1::FeatureSpec& spec : specs) *schema.add_features() = std::move(spec);
  return schema;
}

// Running mean and variance (Welford) of one column.
struct Moments {
  double count = 0, mean = 0, m2 = 0;
  void Add(double x) {
    count += 1;
    const double delta = x - mean;
    mean += delta / count;
    m2 += delta * (x - mean);
  }
  double Std() const { return count > 0 ? std::sqrt(m2 / count) : 0.0; }
};

}  // namespace

absl::StatusOr<std::unique_ptr<FeatureEncoder>> FeatureEncoder::Create(
    const v1::FeatureSchema& schema) {
  if (schema.encoder() == kManipulationEncoder) {
    return features_internal::NewManipulationEncoder(schema);
  }
  if (schema.encoder() == kGenericEncoder) {
    return features_internal::NewGenericEncoder(schema);
  }
  if (schema.encoder() == kGenericV2Encoder) {
    return features_internal::NewGenericV2Encoder(schema);
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown feature encoder \"", schema.encoder(),
                   "\"; this build knows \"", kManipulationEncoder, "\", \"",
                   kGenericEncoder, "\" and \"", kGenericV2Encoder, "\""));
}

absl::StatusOr<v1::FeatureSchema> FitSchema(
    const v1::DatasetInfo& info, const std::vector<const Episode*>& train) {
  return FitSchema(info, train, FitSchemaOptions());
}

absl::StatusOr<v1::FeatureSchema> FitSchema(
    const v1::DatasetInfo& info, const std::vector<const Episode*>& train,
    const FitSchemaOptions& options) {
  if (train.empty()) {
    return absl::InvalidArgumentError("FitSchema: no training episodes");
  }
  if (!std::isfinite(options.min_scale) || options.min_scale <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "FitSchema: min_scale ", options.min_scale, " must be positive"));
  }
  WW_ASSIGN_OR_RETURN(v1::FeatureSchema schema, UnscaledSchema(info, options));
  WW_ASSIGN_OR_RETURN(std::unique_ptr<FeatureEncoder> encoder,
                      FeatureEncoder::Create(schema));
  std::vector<Moments> moments(encoder->size());
  for (const Episode* episode : train) {
    WW_ASSIGN_OR_RETURN(FeatureMatrix x, EncodeEpisode(*encoder, *episode));
    for (int t = 0; t < x.rows(); ++t) {
      for (int j = 0; j < x.cols(); ++j) moments[j].Add(x(t, j));
    }
  }
  for (int j = 0; j < schema.features_size(); ++j) {
    v1::FeatureSpec* spec = schema.mutable_features(j);
    if (spec->kind() != v1::FeatureSpec::KIND_CONTINUOUS) continue;
    spec->set_mean(moments[j].mean);
    const double std = moments[j].Std();
    spec->set_scale(std < options.min_scale ? 1.0 : std);
  }
  return schema;
}

absl::StatusOr<FeatureMatrix> EncodeEpisode(const FeatureEncoder& encoder,
                                            const Episode& episode) {
  FeatureMatrix x(static_cast<Eigen::Index>(episode.steps.size()),
                  encoder.size());
  std::unique_ptr<EncoderState> state = encoder.NewState();
  for (size_t t = 0; t < episode.steps.size(); ++t) {
    const absl::Status status =
        state->Encode(episode.steps[t].observation(), x.row(t).data());
    if (!status.ok()) {
      return absl::Status(status.code(),
                          absl::StrCat("episode \"", episode.info.id(),
                                       "\" step ", t, ": ", status.message()));
    }
  }
  return x;
}

}  // namespace wentwrong
