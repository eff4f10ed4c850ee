// The end-to-end verdict of an evaluation: for every test episode, the
// answer the service gives at End and at the first detection, made by the
// service's own rule (engine/identify/verdict.h) from the engines' verdicts
// and the detection, and how often it is right (docs/evaluation.md, section
// Verdict).
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "engine/eval/metrics.h"
#include "engine/identify/verdict.h"

namespace wentwrong::eval {

// One engine's verdicts on one test episode: on the whole episode (what it
// says at End) and on the steps up to and including the first detection
// (what it says then; none when nothing was detected).
struct EpisodeVerdicts {
  EngineVerdict at_end;
  std::optional<EngineVerdict> at_detection;
};

// The answers on one test episode.
struct EpisodeAnswerRecord {
  int split = 0;  // 0-based
  std::string id;
  int gold = kSafeClass;              // the gold cause
  std::optional<double> onset_t;      // the labelled onset (anomalous only)
  std::optional<int> detection_step;  // the session's first detection
  std::optional<double> detection_t;
  EpisodeAnswer at_end;
  std::optional<double> at_end_onset_t;  // t of at_end.onset_step
  // The answer at the first detection (none when nothing was detected).
  std::optional<EpisodeAnswer> at_detection;
  std::optional<double> at_detection_onset_t;
};

// How often one kind of answer is right. An UNKNOWN answer is never right.
struct AnswerFigures {
  int episodes = 0;
  int right = 0;
  double accuracy = 0;  // right / episodes
  int anomalous = 0;
  int anomalous_right = 0;
  double anomalous_accuracy = 0;
  int safe = 0;
  int safe_right = 0;
  double safe_accuracy = 0;
  // gold (classes) x answer (classes, then UNKNOWN as the last column; the
  // last row stays empty).
  ConfusionMatrix confusion;
  // |answer's onset t - labelled onset t| over the right anomalous answers
  // that have an onset (seconds; 0 when none).
  int onset_errors = 0;
  double onset_error_mean_s = 0;
  double onset_error_median_s = 0;
};

struct VerdictSummary {
  // The options the answers were made with (those of wentwrongd).
  VerdictOptions options;
  // A nominal detector watched the episodes (detection was evaluated).
  bool nominal_detector = false;
  std::vector<std::string> engines;
  // The answer at End.
  AnswerFigures at_end;
  // The answer at the first detection; an episode in which nothing was
  // detected counts as answered safe (nothing was said).
  AnswerFigures at_detection;
  int detected = 0;  // episodes with a detection
  // The answer at End under each gate, the options otherwise the same:
  // "detector" (require_detection, not engines_detect), "detector or
  // engines" (both), "none" (not require_detection), so that one run shows
  // what each gate would answer.
  std::vector<std::pair<std::string, AnswerFigures>> at_end_by_gate;
  std::vector<EpisodeAnswerRecord> episodes;  // split, then test order
};

// The figures of `records` over `num_classes` classes.
AnswerFigures SummariseAnswers(const std::vector<EpisodeAnswerRecord>& records,
                               int num_classes, bool at_detection);

// "majority" or "weighted".
const char* ConsensusRuleName(ConsensusRule rule);

}  // namespace wentwrong::eval
