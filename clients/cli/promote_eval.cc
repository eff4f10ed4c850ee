#include "clients/cli/promote_eval.h"

#include <algorithm>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "clients/cli/raw_agreement.h"
#include "clients/cpp/episode_requests.h"
#include "nlohmann/json.hpp"

namespace wentwrong::cli {

FleetSplit SplitFleet(const Dataset& fleet, int every) {
  FleetSplit split;
  std::map<std::string, int> seen;
  for (size_t i = 0; i < fleet.episodes.size(); ++i) {
    const int j = seen[fleet.episodes[i].info.cause()]++;
    (every > 0 && j % every == every - 1 ? split.held_out : split.train)
        .push_back(static_cast<int>(i));
  }
  return split;
}

absl::StatusOr<Dataset> MergeTrainingData(const Dataset& base,
                                          const Dataset& fleet,
                                          const std::vector<int>& fleet_train) {
  if (base.info.classes_size() == 0 || fleet.info.classes_size() == 0 ||
      base.info.classes(0) != fleet.info.classes(0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the fleet's safe class \"",
        fleet.info.classes_size() > 0 ? fleet.info.classes(0) : "",
        "\" is not the training data's \"",
        base.info.classes_size() > 0 ? base.info.classes(0) : "", "\""));
  }
  if (base.info.observation_kind() != fleet.info.observation_kind()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the fleet's observations are \"", fleet.info.observation_kind(),
        "\", the training data's \"", base.info.observation_kind(), "\""));
  }
  Dataset merged;
  merged.info = base.info;
  std::set<std::string> classes(base.info.classes().begin(),
                                base.info.classes().end());
  for (const std::string& c : fleet.info.classes()) {
    if (classes.insert(c).second) merged.info.add_classes(c);
  }
  merged.info.set_name(absl::StrCat(base.info.name(), "+fleet"));
  merged.episodes = base.episodes;
  std::set<std::string> ids;
  for (const Episode& e : base.episodes) ids.insert(e.info.id());
  for (int i : fleet_train) {
    Episode e = fleet.episodes[i];
    if (!ids.insert(e.info.id()).second) {
      e.info.set_id(absl::StrCat("fleet-", e.info.id()));
      ids.insert(e.info.id());
    }
    merged.episodes.push_back(std::move(e));
  }
  return merged;
}

std::string HoldoutScore::Json() const {
  nlohmann::ordered_json json;
  json["right"] = right;
  json["total"] = total;
  json["accuracy"] = accuracy();
  json["by_cause"] = nlohmann::ordered_json::object();
  for (const auto& [cause, rn] : by_cause) {
    json["by_cause"][cause] = {rn.first, rn.second};
  }
  return json.dump(-1, ' ', false,
                   nlohmann::ordered_json::error_handler_t::replace);
}

std::string HoldoutScore::Line() const {
  std::vector<std::string> causes;
  for (const auto& [cause, rn] : by_cause) {
    causes.push_back(absl::StrFormat("%s %d/%d", cause, rn.first, rn.second));
  }
  return absl::StrFormat("%d/%d right (%.3f): %s", right, total, accuracy(),
                         absl::StrJoin(causes, ", "));
}

HoldoutScore ScoreHoldout(
    const Dataset& fleet, const std::vector<int>& held_out,
    const std::shared_ptr<const service::ServingModelSet>& models,
    const service::SessionOptions& options) {
  HoldoutScore score;
  for (int i : held_out) {
    const Episode& e = fleet.episodes[i];
    const SessionRun run =
        RunInProcess(client::EpisodeRequests(e, {}), models, options);
    const std::string answer =
        run.identification.has_value() ? run.identification->cause() : "-";
    const bool right = answer == e.info.cause();
    ++score.total;
    score.right += right;
    auto& [r, n] = score.by_cause[e.info.cause()];
    ++n;
    r += right;
    score.answers.push_back(answer);
  }
  return score;
}

}  // namespace wentwrong::cli
