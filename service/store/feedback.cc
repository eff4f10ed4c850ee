#include "service/store/feedback.h"

#include <cmath>
#include <string>

#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace wentwrong::store {
namespace {

bool IsCauseName(std::string_view name) {
  if (name.empty() || name.size() > kMaxCauseNameLength) return false;
  if (name[0] < 'A' || name[0] > 'Z') return false;
  for (char c : name) {
    if (!((c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_')) {
      return false;
    }
  }
  return true;
}

// Structural UTF-8 check: lead bytes and continuation bytes.
bool IsUtf8(std::string_view s) {
  size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    const size_t n = c < 0x80         ? 1
                     : (c >> 5) == 6  ? 2
                     : (c >> 4) == 14 ? 3
                     : (c >> 3) == 30 ? 4
                                      : 0;
    if (n == 0 || i + n > s.size()) return false;
    for (size_t k = 1; k < n; ++k) {
      if ((static_cast<unsigned char>(s[i + k]) >> 6) != 2) return false;
    }
    i += n;
  }
  return true;
}

}  // namespace

absl::Status ValidateFeedback(const StoredEpisode& episode,
                              const v1::Feedback& feedback) {
  const auto& classes = episode.record.session().classes();
  bool known = false;
  for (const std::string& c : classes) known = known || c == feedback.cause();
  if (!known) {
    if (feedback.cause() == "UNKNOWN") {
      return absl::InvalidArgumentError(
          "cause: UNKNOWN is no cause; name the cause it was (one of the "
          "model's classes or a new cause name)");
    }
    if (!IsCauseName(feedback.cause())) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "cause \"%s\": not one of the model's classes (%s) nor a new cause "
          "name (1 to %d of A-Z, 0-9 and _, starting with a letter)",
          feedback.cause(), absl::StrJoin(classes, ", "), kMaxCauseNameLength));
    }
  }
  if (feedback.has_onset_seconds()) {
    const double onset = feedback.onset_seconds();
    const double end = episode.entry.duration_seconds();
    if (!std::isfinite(onset) || onset < 0 || onset > end) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "onset_seconds %g: outside the episode (0 to %g s)", onset, end));
    }
    if (!classes.empty() && feedback.cause() == classes[0]) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "onset_seconds: a %s episode has no onset", classes[0]));
    }
  }
  if (feedback.note().size() > kMaxFeedbackNoteBytes) {
    return absl::InvalidArgumentError(
        absl::StrFormat("note: %d bytes, at most %d", feedback.note().size(),
                        kMaxFeedbackNoteBytes));
  }
  if (!IsUtf8(feedback.note())) {
    return absl::InvalidArgumentError("note: not UTF-8");
  }
  return absl::OkStatus();
}

StepLabels LabelSteps(const v1::EpisodeRecord& record,
                      const v1::Feedback& feedback) {
  StepLabels labels;
  labels.cause = feedback.cause();
  const auto& steps = record.steps();
  const uint32_t n = static_cast<uint32_t>(steps.size());
  const auto& classes = record.session().classes();
  if (!classes.empty() && feedback.cause() == classes[0]) {
    labels.onset_step = n;
    return labels;
  }
  if (feedback.has_onset_seconds()) {
    uint32_t i = 0;
    while (i < n &&
           steps[static_cast<int>(i)].result().t() < feedback.onset_seconds()) {
      ++i;
    }
    labels.onset_step = i;
    return labels;
  }
  // The served verdict's onset when it named this cause.
  for (const v1::EpisodeResponse& answer : record.identifications()) {
    for (const v1::EngineVerdict& verdict :
         answer.identification().verdicts()) {
      if (verdict.cause() == feedback.cause() && verdict.has_onset_step()) {
        labels.onset_step = std::min(verdict.onset_step(), n);
        return labels;
      }
    }
  }
  for (uint32_t i = 0; i < n; ++i) {
    if (steps[static_cast<int>(i)].result().detected()) {
      labels.onset_step = i;
      return labels;
    }
  }
  labels.onset_step = 0;
  return labels;
}

}  // namespace wentwrong::store
