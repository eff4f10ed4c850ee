// What makes an operator's feedback on a recorded episode acceptable
// (docs/store.md, "Feedback"). Checked before anything is stored.
#pragma once

#include <cstdint>
#include <string_view>

#include "absl/status/status.h"
#include "service/store/episode_store.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::store {

// A note's most bytes.
inline constexpr size_t kMaxFeedbackNoteBytes = 4096;
// A new cause name's most characters.
inline constexpr size_t kMaxCauseNameLength = 32;

// OK when `feedback` fits `episode`: its cause is one of the episode's
// model classes, or a new cause name (1..kMaxCauseNameLength of A-Z, 0-9
// and _, starting with a letter; not UNKNOWN, which is no cause); its
// onset, when given, is finite and within the episode (0 .. the time of its
// last step), and absent for the safe class (the first of the classes);
// its note at most kMaxFeedbackNoteBytes of UTF-8. InvalidArgument naming
// the field otherwise.
[[nodiscard]] absl::Status ValidateFeedback(const StoredEpisode& episode,
                                            const v1::Feedback& feedback);

// The cause and the first step of it the feedback labels an episode with,
// for a data set: steps before onset_step are the safe class. A safe cause
// labels every step safe (onset_step is the number of steps). Without an
// onset, the served identification's onset is used when it named the same
// cause, else the first step detected, else step 0.
struct StepLabels {
  std::string cause;
  uint32_t onset_step = 0;
};
StepLabels LabelSteps(const v1::EpisodeRecord& record,
                      const v1::Feedback& feedback);

}  // namespace wentwrong::store
