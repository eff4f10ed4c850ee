// Recorded episodes as a data set folder (engine/data's format), so that
// every offline tool runs on fleet data: `wentwrong export` and `wentwrong
// promote` (docs/store.md, "Export").
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/data/dataset.h"
#include "service/store/episode_store.h"
#include "wentwrong/v1/raw.pb.h"

namespace wentwrong::store {

struct ExportOptions {
  // Only episodes with feedback (--labelled-only). Otherwise an unlabelled
  // episode is labelled with its served verdict, and one whose verdict is
  // UNKNOWN is left out (nothing says what it was).
  bool labelled_only = false;
  int64_t since_us = 0;  // started at or after (--since)
  int64_t until_us = 0;  // started before; 0: no bound (--until)
  // The name written in dataset.json.
  std::string name = "fleet";
};

struct ExportResult {
  Dataset dataset;  // episodes in record order, oldest first
  std::vector<std::vector<v1::RawSample>> raw;  // per episode of dataset
  std::vector<bool> labelled;                   // per episode of dataset
  // Why episodes were left out, one line each ("#12 ep7: truncated").
  std::vector<std::string> skipped;
};

// Reads every episode `options` selects from `store` (in pages) and turns
// each into a data set episode: id "<episode id>-r<record id>" (made a safe
// file name), the fused observations as stepped, per-step labels from the
// label (LabelSteps: the safe class before the onset step, the cause from
// it on). Classes: the first selected episode's model classes, then every
// new cause name in order of first use. Left out, with a reason: truncated
// recordings, recordings without steps, generic observations, episodes of
// another safe class than the first's, unlabelled UNKNOWN verdicts.
[[nodiscard]] absl::StatusOr<ExportResult> ExportEpisodes(
    EpisodeStore& store, const ExportOptions& options);

// Writes `result` to `dir` as a data set folder, with raw/<id>.rawpb for the
// episodes that have raw samples.
[[nodiscard]] absl::Status WriteExport(const ExportResult& result,
                                       const std::string& dir);

}  // namespace wentwrong::store
