// Reading a bag's episodes through the bridge's assembler.
#include <exception>
#include <map>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "clients/ros/bag/bag.h"
#include "clients/ros/core/episode_assembler.h"
#include "clients/ros/node/ros_messages.h"
#include "rosbag/bag.h"
#include "rosbag/view.h"

namespace wentwrong::ros_bridge {

absl::StatusOr<std::vector<BagEpisode>> ReadBagEpisodes(
    const std::filesystem::path& path, const BridgeMapping& mapping,
    std::vector<EpisodeLabel>* labels) {
  std::vector<BagEpisode> episodes;
  try {
    rosbag::Bag bag;
    try {
      bag.open(path.string(), rosbag::bagmode::Read);
    } catch (const std::exception& e) {
      return absl::InvalidArgumentError(
          absl::StrCat(path.string(), ": not a readable bag: ", e.what()));
    }
    rosbag::View view(bag);
    std::map<std::string, std::string> types;  // topic -> type in the bag
    for (const rosbag::ConnectionInfo* c : view.getConnections()) {
      types[c->topic] = c->datatype;
    }
    std::map<std::string, std::string>
        wanted;  // topic -> type the mapping reads
    wanted[mapping.episode_topic] = kStringType;
    if (!mapping.plan_topic.empty()) wanted[mapping.plan_topic] = kStringType;
    if (!mapping.label_topic.empty() && labels != nullptr) {
      wanted[mapping.label_topic] = kStringType;
    }
    for (const InputMapping& input : mapping.inputs) {
      wanted[input.topic] = input.type;
    }
    std::vector<std::string> present;
    for (const auto& [topic, type] : types) {
      present.push_back(absl::StrCat(topic, " (", type, ")"));
    }
    for (const auto& [topic, type] : wanted) {
      auto found = types.find(topic);
      if (found == types.end()) {
        return absl::InvalidArgumentError(absl::StrCat(
            path.string(), ": topic ", topic, " (", type,
            ") is not in the bag; it holds: ", absl::StrJoin(present, ", ")));
      }
      if (found->second != type) {
        return absl::InvalidArgumentError(
            absl::StrCat(path.string(), ": topic ", topic, " holds ",
                         found->second, " messages; the mapping reads ", type));
      }
    }
    EpisodeAssembler assembler(mapping);
    std::vector<v1::EpisodeRequest> requests;
    for (const rosbag::MessageInstance& m : view) {
      auto want = wanted.find(m.getTopic());
      if (want == wanted.end()) continue;
      absl::StatusOr<RobotMessage> message = FromBag(m, want->second);
      if (!message.ok()) {
        return absl::InvalidArgumentError(absl::StrCat(
            path.string(), ": ", std::string(message.status().message())));
      }
      requests.clear();
      absl::Status handled = assembler.Handle(*message, &requests);
      if (!handled.ok()) {
        return absl::InvalidArgumentError(
            absl::StrCat(path.string(), ": at ", m.getTime().toSec(),
                         " s: ", std::string(handled.message())));
      }
      for (v1::EpisodeRequest& r : requests) {
        if (r.has_start()) {
          episodes.push_back(BagEpisode{r.start().episode_id(), {}});
        }
        if (!episodes.empty()) episodes.back().requests.push_back(std::move(r));
      }
    }
    requests.clear();
    if (assembler.EndNow(&requests)) {
      for (v1::EpisodeRequest& r : requests) {
        episodes.back().requests.push_back(std::move(r));
      }
    }
    if (labels != nullptr) *labels = assembler.labels();
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": cannot read the bag: ", e.what()));
  }
  return episodes;
}

}  // namespace wentwrong::ros_bridge
