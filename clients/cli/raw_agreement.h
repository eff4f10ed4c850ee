// `wentwrong replay --compare-raw`: every episode of a data set that has a
// raw stream (raw/<id>.rawpb) runs through two in-process sessions on the
// same model set, one fed the fused observations as recorded, one the raw
// form (clients/cpp RawEpisodeRequests). Per episode it prints the two
// consensus causes and onsets; then the agreement over all episodes, and,
// per modality, on how many steps the server's fusion differs from the
// recorded one (so that a disagreement can be traced to a sensor).
#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "clients/cpp/episode_requests.h"
#include "engine/data/dataset.h"
#include "service/serving_models.h"
#include "service/session.h"

namespace wentwrong::cli {

// One episode's requests through an in-process session on `models`: its
// identification at End (none when the session did not get that far), the
// observations it stepped and the refusals.
struct SessionRun {
  std::optional<v1::Identification> identification;
  std::vector<v1::Observation> observations;
  std::vector<v1::EpisodeResponse> errors;
};
SessionRun RunInProcess(
    const std::vector<v1::EpisodeRequest>& requests,
    const std::shared_ptr<const service::ServingModelSet>& models,
    const service::SessionOptions& options);

struct RawAgreementOptions {
  // Folder of <name>/<version>/ model sets, and the set to load (its
  // newest complete version).
  std::filesystem::path models = "models";
  std::string model_set = "default";
  // Start of both streams (engines, start options); the fused stream also
  // takes its plan_events setting.
  client::EpisodeRequestOptions requests;
  // Both sessions' limits, raw fusion included.
  service::SessionOptions session;
};

// Runs the comparison on `dataset` (read from folder `dir`) and prints it
// to stdout. Returns 0 when every episode ran both ways without a refused
// request, 1 otherwise (a missing raw stream, a model set that does not
// load).
int RunRawAgreement(const Dataset& dataset, const std::filesystem::path& dir,
                    const RawAgreementOptions& options);

}  // namespace wentwrong::cli
