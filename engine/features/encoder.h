// Feature encoding: a fused observation becomes a fixed-size vector x_t.
// The schema (names, kinds, scaling) is fitted on training data and stored in
// every model bundle, so that serving encodes exactly as training did.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "engine/core/types.h"
#include "engine/data/dataset.h"
#include "wentwrong/v1/model.pb.h"
#include "wentwrong/v1/observation.pb.h"

namespace wentwrong {

// Per-episode encoding state (e.g. where each object was last seen). Not
// thread-safe; one per episode.
class EncoderState {
 public:
  virtual ~EncoderState() = default;
  // Writes the scaled feature vector of `observation` to out[0..size()).
  // Observations must come in time order. Returns InvalidArgument naming the
  // field for an observation of the wrong kind or with a non-finite value;
  // the state is then unchanged.
  [[nodiscard]] virtual absl::Status Encode(const v1::Observation& observation,
                                            float* out) = 0;
};

// Immutable after Create; safe for concurrent use.
class FeatureEncoder {
 public:
  virtual ~FeatureEncoder() = default;
  FeatureEncoder(const FeatureEncoder&) = delete;
  FeatureEncoder& operator=(const FeatureEncoder&) = delete;

  // Builds the encoder that `schema.encoder` names ("manipulation/v1",
  // "generic/v1", "generic/v2"). InvalidArgument for an unknown encoder or a
  // schema whose features do not match what that encoder produces.
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<FeatureEncoder>> Create(
      const v1::FeatureSchema& schema);

  virtual int size() const = 0;
  virtual const v1::FeatureSchema& schema() const = 0;
  virtual std::unique_ptr<EncoderState> NewState() const = 0;

 protected:
  FeatureEncoder() = default;
};

// The schema for `info`'s kind of observation, with the scaling of every
// continuous feature fitted on `train` (mean and standard deviation over all
// their steps). InvalidArgument if `train` is empty or an observation does
// not encode.
[[nodiscard]] absl::StatusOr<v1::FeatureSchema> FitSchema(
    const v1::DatasetInfo& info, const std::vector<const Episode*>& train);

// How FitSchema fits the scaling.
struct FitSchemaOptions {
  // A continuous feature whose fitted standard deviation is below this is
  // constant on the training data: it gets scale 1 (centred, not amplified),
  // so that a value it takes later does not blow up. Default 1e-3.
  double min_scale = 1e-3;
  // The encoder for observation_kind "generic": "generic/v2" (default) or
  // "generic/v1" (the values alone, as models trained before v2 have).
  std::string generic_encoder = "generic/v2";
  // generic/v2's trailing windows, in steps (each in [2, 1000], distinct).
  // Default {5, 20}: 5 steps follow a transient (a contact, a slip) within
  // a few samples at the 10-50 Hz of robot force and joint streams; 20
  // steps summarise the regime the arm is in over about a second, long
  // enough to smooth sensor noise and short enough to move within an
  // action. `--tune` may choose others (docs/features.md).
  std::vector<int> windows = {5, 20};
};

// FitSchema with explicit options. InvalidArgument also for a min_scale that
// is not a positive finite number.
[[nodiscard]] absl::StatusOr<v1::FeatureSchema> FitSchema(
    const v1::DatasetInfo& info, const std::vector<const Episode*>& train,
    const FitSchemaOptions& options);

// Encodes every step of `episode` with a fresh state: row t is x_t.
// InvalidArgument naming the episode and step when a step does not encode.
[[nodiscard]] absl::StatusOr<FeatureMatrix> EncodeEpisode(
    const FeatureEncoder& encoder, const Episode& episode);

}  // namespace wentwrong
