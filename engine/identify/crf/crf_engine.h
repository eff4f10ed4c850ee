// The CRF engine behind "crf-lbfgs" and "crf-arow" (one model, two
// trainers) and its bundle.
//
// Bundle parameters (model.proto Tensor, float32):
//   crf.bin_counts   [F]      per feature: -1 for an indicator, else its
//                             number of interior bin edges
//   crf.bin_edges    [E]      every continuous feature's edges in order
//   crf.state        [A, L]   state weights, A attributes (crf_features.h)
//   crf.transitions  [L, L]   trans[previous label][label]
// with L the bundle's class count.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/identify/crf/crf_features.h"
#include "engine/identify/engine.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::crf {

inline constexpr char kLbfgsEngine[] = "crf-lbfgs";
inline constexpr char kArowEngine[] = "crf-arow";

// A bundle holding `map` and `weights` (CrfShape layout for classes.size()
// labels and map.num_attributes() attributes) for engine `name`, with the
// classes filled in and no schema or provenance.
v1::ModelBundle MakeCrfBundle(const std::string& name,
                              const std::vector<std::string>& classes,
                              const AttributeMap& map,
                              const std::vector<double>& weights);

// A CRF bundle's bins and weights (CrfShape layout), checked as
// LoadCrfEngine checks them.
struct CrfModel {
  AttributeMap map;
  std::vector<double> weights;
};
[[nodiscard]] absl::StatusOr<CrfModel> ReadCrfModel(
    const v1::ModelBundle& bundle);

// Builds the engine from a bundle of either CRF kind. InvalidArgument naming
// the parameter when one is missing, has the wrong shape for the class count
// and bins, or holds a non-finite weight; or when the schema's feature count
// disagrees with crf.bin_counts.
[[nodiscard]] absl::StatusOr<std::unique_ptr<Engine>> LoadCrfEngine(
    const v1::ModelBundle& bundle);

}  // namespace wentwrong::crf
