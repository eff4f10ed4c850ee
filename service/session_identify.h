// The identification a session makes at its first detection and at End:
// every engine labels the whole history, votes and finds the onset; the
// verdicts make the consensus cause. Private to service/session*.cc.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "engine/evidence/evidence.h"
#include "engine/identify/engine.h"
#include "service/session.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::service::session_internal {

// The actions an episode ran, kept compactly: (first step, action) for
// every step where the action changed.
class ActionHistory {
 public:
  // Records `action` for step `step` (steps come in order); stores it only
  // when it differs from the previous step's.
  void Record(uint32_t step, const v1::ActionState& action);
  // Whether Record would store `action` (it differs from the last stored).
  bool WouldRecord(const v1::ActionState& action) const;
  // The action running at `step` (none before the first record).
  const v1::ActionState& At(uint32_t step) const;
  size_t changes() const { return changes_.size(); }

 private:
  std::vector<std::pair<uint32_t, v1::ActionState>> changes_;
};

// What the identification reads: the history so far.
struct HistoryView {
  const float* x = nullptr;  // steps x width floats, row-major
  uint32_t steps = 0;
  int width = 0;
  const double* times = nullptr;  // t of each step
  const ActionHistory* actions = nullptr;
};

// Everything else it needs.
struct IdentifyContext {
  const std::vector<std::shared_ptr<const Engine>>* engines = nullptr;
  const std::vector<std::string>* classes = nullptr;
  // Each engine's consensus weight, in `engines` order.
  const std::vector<double>* weights = nullptr;
  const SessionOptions* options = nullptr;
  bool include_labels = false;
  const std::optional<v1::Detection>* detection = nullptr;
  // A nominal detector watches the session (SessionInfo.nominal_detector).
  bool nominal_detector = false;
  const evidence::EvidenceRecorder* recorder = nullptr;
};

// An upper bound of the serialized size of any Identification a session
// with `classes`, `engines` engines and `options` makes, every client string
// at its limit: the verdicts (labels of max_steps steps when
// `include_labels`), their onset actions, the detection and at most
// options.evidence.max_items evidence items, with the model set's longest
// engine, class and feature names; the EpisodeResponse around it included.
size_t IdentificationBound(const ServingModelSet& models, int engines,
                           bool include_labels, const SessionOptions& options);

// The identification of `history`. seconds[i] is engine i's labelling time.
v1::Identification Identify(v1::Identification::Trigger trigger,
                            const HistoryView& history,
                            const IdentifyContext& context,
                            std::vector<double>* seconds);

}  // namespace wentwrong::service::session_internal
