// The episode's answer from its engines' labellings and its detection: each
// engine's verdict (vote, onset, confidence), the consensus of the verdicts,
// the UNKNOWN rule and the detection gate. One function, called by the
// service's Session at its first detection and at End, and by
// `wentwrong eval` for the end-to-end figure, so the two cannot disagree.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "engine/core/types.h"
#include "engine/identify/engine.h"
#include "engine/identify/vote.h"

namespace wentwrong {

// The answer's cause when something was detected and no engine is confident
// of a known anomaly cause (the service names it "UNKNOWN").
inline constexpr int kUnknownClass = -1;
// The cause name of kUnknownClass in answers and reports.
inline constexpr char kUnknownCause[] = "UNKNOWN";

// How the verdicts of the engines make one cause.
enum class ConsensusRule {
  // Each verdict counts 1.
  kMajority = 0,
  // Each verdict counts VerdictOptions::weights of its engine (1 for an
  // engine without a weight).
  kWeighted = 1,
};

struct VerdictOptions {
  // How one engine's labels become its verdict (default: the vote's
  // defaults).
  VoteOptions vote;
  // A detected anomaly is UNKNOWN when no engine's confidence in its known
  // anomaly cause reaches this (wentwrongd --unknown-confidence; in [0, 1]).
  double unknown_confidence = 0.5;
  // With a nominal detector watching the episode, an episode in which
  // nothing was detected is safe: identification follows detection, as in
  // the paper (wentwrongd --require-detection). Each engine's verdict is
  // still reported as it voted.
  bool require_detection = true;
  // With require_detection, the engines may also detect: when more than
  // half of the verdicts' weight names an anomaly cause with confidence >=
  // unknown_confidence, the episode counts as detected by its engines
  // (wentwrongd --engines-detect). On by default: on real robot runs the
  // nominal detector misses most anomalies the engines name, and on the
  // simulated sets it answered no safe episode anomalous
  // (docs/detection.md, section The verdict's gate).
  bool engines_detect = true;
  // The consensus rule (default: the plain majority).
  ConsensusRule rule = ConsensusRule::kMajority;
  // Per engine name, the weight of its verdict under kWeighted (>= 0).
  std::map<std::string, double> weights;
};

// One engine's verdict on a history.
struct EngineVerdict {
  std::string engine;
  // The voted class (kSafeClass when no anomaly class wins).
  int cause = kSafeClass;
  // Steps per class, safe included (all 0 when the engine could not label).
  std::vector<int> votes;
  // First step of the cause's onset run; -1 for a safe verdict.
  int onset_step = -1;
  // For an anomaly cause, the mean posterior of the cause over the steps
  // from its onset on (an onset far off lowers it); for a safe verdict, the
  // mean posterior of the safe class over every step.
  double confidence = 0;
};

// The verdict of `engine` from its labelling of a history (`num_classes`
// classes, the vote's rule).
EngineVerdict VerdictOf(const std::string& engine, const Labelling& labelling,
                        int num_classes, const VoteOptions& vote);

// The verdict of an engine that could not label (no steps): safe, no votes,
// confidence 0.
EngineVerdict NoVerdict(const std::string& engine, int num_classes);

// The episode's answer.
struct EpisodeAnswer {
  // A class index, or kUnknownClass.
  int cause = kSafeClass;
  // The step the answer's evidence is explained at: the onset of the engine
  // most confident of the cause among those that gave it; the detection's
  // step for UNKNOWN; -1 when there is none (safe).
  int onset_step = -1;
};

// The answer from `verdicts` (in engine order) and the first detection's
// step, if anything was detected; `nominal_detector` says a nominal
// detector watched the episode.
//
// - Nothing detected: with nominal_detector and options.require_detection,
//   safe, unless options.engines_detect and the engines detect (more than
//   half of the verdicts' weight is on confident anomaly verdicts): then
//   the consensus of the confident anomaly verdicts; without
//   nominal_detector or require_detection, the consensus of the verdicts.
// - Detected: the consensus of the verdicts if it is an anomaly cause; if
//   the consensus is safe, the consensus of the verdicts of an anomaly cause
//   with confidence >= unknown_confidence; UNKNOWN (onset: the detection's
//   step) when there is no such verdict.
//
// The consensus is the cause with the largest tally (kMajority: the count
// of verdicts; kWeighted: the sum of their engines' weights); ties go to the
// cause with the earliest onset, then to the one whose first verdict comes
// first in engine order. With no verdict it is safe.
EpisodeAnswer DecideAnswer(const std::vector<EngineVerdict>& verdicts,
                           std::optional<int> detection_step,
                           bool nominal_detector,
                           const VerdictOptions& options);

// Empty when `options` are valid, else what is wrong, naming the field.
std::string CheckVerdictOptions(const VerdictOptions& options);

}  // namespace wentwrong
