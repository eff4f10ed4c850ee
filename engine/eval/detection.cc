#include "engine/eval/detection.h"

#include <chrono>
#include <optional>
#include <string>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/features/encoder.h"

namespace wentwrong::eval {
namespace {

// Records a detection at time t (onset_t: the episode's, if anomalous).
void Record(double t, const std::optional<double>& onset_t,
            MethodDetection* m) {
  if (!m->first_t.has_value()) m->first_t = t;
  if (onset_t.has_value() && t >= *onset_t && !m->after_onset_t.has_value()) {
    m->after_onset_t = t;
  }
}

}  // namespace

std::optional<double> LabelledOnsetTime(const Episode& e,
                                        const std::string& safe) {
  if (e.info.cause() == safe) return std::nullopt;
  if (e.info.has_onset_t()) return e.info.onset_t();
  for (const v1::EpisodeStep& s : e.steps) {
    if (s.label() != safe) return s.observation().t();
  }
  return e.steps.empty() ? 0.0 : e.steps[0].observation().t();
}

absl::StatusOr<std::vector<EpisodeDetection>> DetectOnTest(
    const v1::ModelBundle& bundle, const Dataset& dataset,
    const std::vector<int>& test, const DetectionOptions& options) {
  WW_ASSIGN_OR_RETURN(std::unique_ptr<detect::NominalDetector> detector,
                      detect::NominalDetector::Load(bundle));
  WW_ASSIGN_OR_RETURN(std::unique_ptr<FeatureEncoder> encoder,
                      FeatureEncoder::Create(bundle.schema()));
  const std::string& safe = dataset.info.classes(0);
  std::vector<EpisodeDetection> out;
  for (int i : test) {
    if (i < 0 || i >= static_cast<int>(dataset.episodes.size())) {
      return absl::InvalidArgumentError(
          absl::StrCat("detection: episode index ", i, " out of range"));
    }
    const Episode& e = dataset.episodes[i];
    absl::StatusOr<FeatureMatrix> x = EncodeEpisode(*encoder, e);
    if (!x.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("episode ", e.info.id(), ": ", x.status().message()));
    }
    EpisodeDetection& d = out.emplace_back();
    d.id = e.info.id();
    d.cause = e.info.cause();
    d.onset_t = LabelledOnsetTime(e, safe);
    std::unique_ptr<detect::DetectorState> state = detector->NewState();
    detect::ExpectationMonitor rules(options.rules);
    for (size_t t = 0; t < e.steps.size(); ++t) {
      const v1::Observation& obs = e.steps[t].observation();
      const v1::ManipulationObservation& m = obs.manipulation();
      const bool nominal = state->Step(x->row(t).data(), m.action().type()) > 0;
      const bool rule =
          obs.has_manipulation() &&
          rules.Step(static_cast<uint32_t>(t), m, obs.t(), m.action())
              .has_value();
      using M = DetectionMethod;
      if (nominal) Record(obs.t(), d.onset_t, &d.methods[int(M::kNominal)]);
      if (rule) Record(obs.t(), d.onset_t, &d.methods[int(M::kRules)]);
      if (nominal || rule) {
        Record(obs.t(), d.onset_t, &d.methods[int(M::kCombined)]);
        if (!d.first_step.has_value()) d.first_step = static_cast<int>(t);
      }
    }
  }
  return out;
}

absl::StatusOr<std::vector<EpisodeDetection>> DetectOnSplit(
    const Dataset& dataset, const std::vector<int>& train,
    const std::vector<int>& test, uint64_t seed,
    const DetectionOptions& options, double* train_seconds,
    v1::ModelBundle* bundle_out) {
  detect::DetectorTrainOptions train_options = options.detector;
  train_options.seed = seed;
  const auto start = std::chrono::steady_clock::now();
  WW_ASSIGN_OR_RETURN(v1::ModelBundle bundle,
                      detect::TrainDetector(dataset, train, train_options));
  if (train_seconds != nullptr) {
    *train_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
  }
  absl::StatusOr<std::vector<EpisodeDetection>> detections =
      DetectOnTest(bundle, dataset, test, options);
  if (bundle_out != nullptr) *bundle_out = std::move(bundle);
  return detections;
}

DetectionSummary SummariseDetection(
    const std::vector<std::vector<EpisodeDetection>>& splits,
    const DetectionOptions& options, double train_seconds) {
  DetectionSummary s;
  s.early_tolerance_s = options.early_tolerance_s;
  s.window = options.detector.window;
  s.states = options.detector.states;
  s.false_alarm_rate = options.detector.false_alarm_rate;
  s.persistence = options.rules.persistence;
  s.train_seconds = train_seconds;
  for (int m = 0; m < kNumDetectionMethods; ++m) {
    s.methods.push_back(SummariseMethod(static_cast<DetectionMethod>(m), splits,
                                        options.early_tolerance_s));
  }
  return s;
}

}  // namespace wentwrong::eval
