// The checks behind ValidateEpisode, split so that the reader can apply them
// line by line as it streams a file.
#pragma once

#include <optional>
#include <string>

#include "absl/status/status.h"
#include "wentwrong/v1/dataset.pb.h"

namespace wentwrong::data_internal {

// The manifest line alone: a safe id, a cause in info.classes, finite onset_t,
// non-negative onset_step and cause_step. `where` prefixes the error.
[[nodiscard]] absl::Status ValidateEpisodeInfo(const v1::DatasetInfo& info,
                                               const v1::EpisodeInfo& episode,
                                               const std::string& where);

// The manifest line against the number of steps its file holds: `steps`
// equal to it, onset_step and cause_step below it.
[[nodiscard]] absl::Status ValidateStepCount(const v1::EpisodeInfo& episode,
                                             size_t steps,
                                             const std::string& where);

// One step: the observation kind of the set, finite values, a label in
// info.classes, a time after `previous_t` (when given); generic steps carry
// exactly info.numeric_names and declared categorical values.
[[nodiscard]] absl::Status ValidateStep(const v1::DatasetInfo& info,
                                        const v1::EpisodeStep& step,
                                        std::optional<double> previous_t,
                                        const std::string& where);

}  // namespace wentwrong::data_internal
