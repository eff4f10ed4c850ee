#include "clients/ros/core/mapping.h"

#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "nlohmann/json.hpp"

namespace wentwrong::ros_bridge {
namespace {

using Json = nlohmann::json;

struct FeedInfo {
  Feed feed;
  const char* name;
  std::vector<std::string> types;  // the message types that can feed it
};

const std::vector<FeedInfo>& Feeds() {
  static const std::vector<FeedInfo> kFeeds = {
      {Feed::kFingerPosition, "gripper.finger_position", {kJointStateType}},
      {Feed::kGripperForce,
       "gripper.force_n",
       {kJointStateType, kWrenchStampedType}},
      {Feed::kGripperPosition,
       "gripper.position",
       {kPointStampedType, kPoseStampedType}},
      {Feed::kLaser, "laser.distance_m", {kRangeType, kLaserScanType}},
      {Feed::kAudio, "audio", {kStringType}},
      {Feed::kObjects, "objects", {kStringType}},
      {Feed::kObservation, "observation", {kStringType}},
      {Feed::kGeneric, "generic", {kFloat64ArrayType}},
  };
  return kFeeds;
}

bool IsRawFeed(Feed feed) {
  return feed != Feed::kObservation && feed != Feed::kGeneric;
}

absl::Status Bad(const std::string& where, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(where, ": ", what));
}

absl::Status CheckKeys(const Json& object, const std::set<std::string>& known,
                       const std::string& where) {
  for (const auto& [key, value] : object.items()) {
    if (!known.count(key)) {
      return Bad(absl::StrCat(where, key),
                 absl::StrCat(
                     "unknown key (known: ", absl::StrJoin(known, ", "), ")"));
    }
  }
  return absl::OkStatus();
}

// The string at `key` (absent: *out unchanged); an error names the key.
absl::Status GetString(const Json& object, const char* key,
                       const std::string& where, std::string* out) {
  if (!object.contains(key)) return absl::OkStatus();
  if (!object[key].is_string()) {
    return Bad(absl::StrCat(where, key), "not a string");
  }
  *out = object[key].get<std::string>();
  return absl::OkStatus();
}

absl::Status GetNumber(const Json& object, const char* key,
                       const std::string& where, double* out) {
  if (!object.contains(key)) return absl::OkStatus();
  if (!object[key].is_number() || !std::isfinite(object[key].get<double>())) {
    return Bad(absl::StrCat(where, key), "not a finite number");
  }
  *out = object[key].get<double>();
  return absl::OkStatus();
}

absl::Status CheckTopic(const std::string& topic, const std::string& where) {
  if (topic.empty() || topic[0] != '/') {
    return Bad(where, absl::StrCat("\"", topic,
                                   "\" is not a topic name (one starting "
                                   "with '/')"));
  }
  return absl::OkStatus();
}

absl::StatusOr<InputMapping> ParseInput(const Json& item,
                                        const std::string& where) {
  if (!item.is_object()) return Bad(where, "not an object");
  absl::Status s = CheckKeys(item,
                             {"topic", "type", "feeds", "joint", "component",
                              "beam", "scale", "offset", "columns"},
                             where + ".");
  if (!s.ok()) return s;
  InputMapping input;
  std::string feed;
  for (absl::Status step :
       {GetString(item, "topic", where + ".", &input.topic),
        GetString(item, "type", where + ".", &input.type),
        GetString(item, "feeds", where + ".", &feed),
        GetString(item, "joint", where + ".", &input.joint),
        GetString(item, "component", where + ".", &input.component),
        GetNumber(item, "scale", where + ".", &input.scale),
        GetNumber(item, "offset", where + ".", &input.offset)}) {
    if (!step.ok()) return step;
  }
  s = CheckTopic(input.topic, where + ".topic");
  if (!s.ok()) return s;
  const FeedInfo* info = nullptr;
  std::vector<std::string> names;
  for (const FeedInfo& f : Feeds()) {
    names.push_back(f.name);
    if (feed == f.name) info = &f;
  }
  if (info == nullptr) {
    return Bad(where + ".feeds",
               absl::StrCat("\"", feed, "\" is not a field the bridge feeds (",
                            absl::StrJoin(names, ", "), ")"));
  }
  input.feed = info->feed;
  bool type_ok = false;
  for (const std::string& t : info->types) type_ok |= t == input.type;
  if (!type_ok) {
    return Bad(
        where + ".type",
        absl::StrCat("\"", input.type, "\" cannot feed ", info->name, " (want ",
                     absl::StrJoin(info->types, " or "), ")"));
  }
  if (input.type == kWrenchStampedType) {
    const std::set<std::string> kComponents = {"x", "y", "z", "norm"};
    if (!kComponents.count(input.component)) {
      return Bad(
          where + ".component",
          absl::StrCat("\"", input.component, "\" is not x, y, z or norm"));
    }
  }
  if (item.contains("beam")) {
    if (!item["beam"].is_number_integer() || item["beam"].get<int64_t>() < -1) {
      return Bad(where + ".beam", "not an index >= 0 (or -1: the middle)");
    }
    input.beam = item["beam"].get<int64_t>();
  }
  if (item.contains("columns")) {
    if (!item["columns"].is_array()) {
      return Bad(where + ".columns", "not an array of names");
    }
    std::set<std::string> seen;
    for (size_t i = 0; i < item["columns"].size(); ++i) {
      const Json& c = item["columns"][i];
      const std::string at = absl::StrCat(where, ".columns[", i, "]");
      if (!c.is_string() || c.get<std::string>().empty()) {
        return Bad(at, "not a non-empty name");
      }
      if (!seen.insert(c.get<std::string>()).second) {
        return Bad(at,
                   absl::StrCat("\"", c.get<std::string>(), "\" given twice"));
      }
      input.columns.push_back(c.get<std::string>());
    }
  }
  if (input.feed == Feed::kGeneric && input.columns.empty()) {
    return Bad(where + ".columns", "a generic input needs its column names");
  }
  return input;
}

}  // namespace

const char* FeedName(Feed feed) {
  for (const FeedInfo& f : Feeds()) {
    if (f.feed == feed) return f.name;
  }
  return "?";
}

const InputMapping* BridgeMapping::Find(Feed feed) const {
  for (const InputMapping& input : inputs) {
    if (input.feed == feed) return &input;
  }
  return nullptr;
}

bool BridgeMapping::raw() const {
  return !inputs.empty() && IsRawFeed(inputs.front().feed);
}

absl::StatusOr<BridgeMapping> ParseMapping(const std::string& text,
                                           const std::string& source) {
  const Json root = Json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (root.is_discarded()) return Bad(source, "not valid JSON");
  if (!root.is_object()) return Bad(source, "not a JSON object");
  const std::string where = source + ": ";
  absl::Status s =
      CheckKeys(root,
                {"episode_topic", "plan_topic", "label_topic", "inputs",
                 "gripper_wait_s", "reorder_s", "max_held_requests",
                 "max_pending_readings", "max_part_history", "max_kept_bytes"},
                where);
  if (!s.ok()) return s;
  BridgeMapping mapping;
  for (absl::Status step :
       {GetString(root, "episode_topic", where, &mapping.episode_topic),
        GetString(root, "plan_topic", where, &mapping.plan_topic),
        GetString(root, "label_topic", where, &mapping.label_topic),
        GetNumber(root, "gripper_wait_s", where, &mapping.gripper_wait_s),
        GetNumber(root, "reorder_s", where, &mapping.reorder_s)}) {
    if (!step.ok()) return step;
  }
  s = CheckTopic(mapping.episode_topic, where + "episode_topic");
  if (!s.ok()) return s;
  if (!mapping.plan_topic.empty()) {
    s = CheckTopic(mapping.plan_topic, where + "plan_topic");
    if (!s.ok()) return s;
  }
  if (!mapping.label_topic.empty()) {
    s = CheckTopic(mapping.label_topic, where + "label_topic");
    if (!s.ok()) return s;
  }
  if (!(mapping.gripper_wait_s >= 0 && mapping.gripper_wait_s <= 10)) {
    return Bad(where + "gripper_wait_s", "must be 0 .. 10 s");
  }
  if (!(mapping.reorder_s >= 0 && mapping.reorder_s <= 10)) {
    return Bad(where + "reorder_s", "must be 0 .. 10 s");
  }
  for (auto [key, value] :
       std::initializer_list<std::pair<const char*, uint64_t*>>{
           {"max_held_requests", &mapping.max_held_requests},
           {"max_pending_readings", &mapping.max_pending_readings},
           {"max_part_history", &mapping.max_part_history},
           {"max_kept_bytes", &mapping.max_kept_bytes}}) {
    if (!root.contains(key)) continue;
    if (!root[key].is_number_unsigned() || root[key].get<uint64_t>() == 0) {
      return Bad(where + key, "must be an integer >= 1");
    }
    *value = root[key].get<uint64_t>();
  }
  if (!root.contains("inputs") || !root["inputs"].is_array() ||
      root["inputs"].empty()) {
    return Bad(where + "inputs", "an array of at least one input is needed");
  }
  std::map<std::string, std::string> topic_types;  // topic -> type
  std::map<std::string, std::string> topic_owner;  // topic -> first user
  for (size_t i = 0; i < root["inputs"].size(); ++i) {
    const std::string at = absl::StrCat(where, "inputs[", i, "]");
    absl::StatusOr<InputMapping> input = ParseInput(root["inputs"][i], at);
    if (!input.ok()) return input.status();
    if (mapping.Find(input->feed) != nullptr) {
      return Bad(at + ".feeds",
                 absl::StrCat(FeedName(input->feed), " is fed twice"));
    }
    if (!mapping.inputs.empty() &&
        IsRawFeed(input->feed) != IsRawFeed(mapping.inputs.front().feed)) {
      return Bad(at + ".feeds",
                 absl::StrCat(FeedName(input->feed),
                              ": raw inputs cannot be mixed with fused or "
                              "generic ones (",
                              FeedName(mapping.inputs.front().feed), ")"));
    }
    for (const std::string& fixed :
         {mapping.episode_topic, mapping.plan_topic, mapping.label_topic}) {
      if (input->topic == fixed) {
        return Bad(
            at + ".topic",
            absl::StrCat(input->topic,
                         " is already the episode, plan or label topic"));
      }
    }
    auto known = topic_types.find(input->topic);
    if (known != topic_types.end() &&
        !(known->second == kJointStateType && input->type == kJointStateType)) {
      return Bad(at + ".topic",
                 absl::StrCat(input->topic, " is already read by ",
                              topic_owner[input->topic]));
    }
    topic_types[input->topic] = input->type;
    topic_owner.emplace(input->topic, at);
    mapping.inputs.push_back(*std::move(input));
  }
  if (mapping.Find(Feed::kFingerPosition) == nullptr &&
      (mapping.Find(Feed::kGripperForce) != nullptr ||
       mapping.Find(Feed::kGripperPosition) != nullptr)) {
    return Bad(where + "inputs",
               "gripper.force_n or gripper.position without "
               "gripper.finger_position (whose messages make the readings)");
  }
  return mapping;
}

absl::StatusOr<BridgeMapping> ReadMappingFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) {
    return absl::NotFoundError(
        absl::StrCat(path, ": cannot read the mapping file"));
  }
  std::stringstream text;
  text << in.rdbuf();
  return ParseMapping(text.str(), path);
}

}  // namespace wentwrong::ros_bridge
