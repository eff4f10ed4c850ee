// export-rosbag: a data set's episodes as the topics a robot publishes.
#include <algorithm>
#include <exception>

#include "absl/strings/str_cat.h"
#include "clients/cpp/episode_requests.h"
#include "clients/ros/bag/bag.h"
#include "clients/ros/core/robot_message.h"
#include "clients/ros/node/ros_messages.h"
#include "engine/data/raw_stream.h"
#include "google/protobuf/util/json_util.h"
#include "nlohmann/json.hpp"
#include "rosbag/bag.h"

namespace wentwrong::ros_bridge {
namespace {

std::string ProtoJson(const google::protobuf::Message& m) {
  std::string text;
  (void)google::protobuf::util::MessageToJsonString(m, &text);
  return text;
}

std_msgs::String StringMessage(const std::string& data) {
  std_msgs::String m;
  m.data = data;
  return m;
}

// The ROS reading whose mapped value (scale * reading + offset) is `value`.
double Unmapped(const InputMapping& input, double value) {
  return (value - input.offset) / input.scale;
}

// What a raw mapping needs to write raw samples, or an error naming it.
absl::Status CheckRawMapping(const BridgeMapping& mapping) {
  auto missing = [](const char* what) {
    return absl::InvalidArgumentError(
        absl::StrCat("export-rosbag: the mapping has no input for ", what,
                     " (docs/ros.md: the bag carries every raw sensor)"));
  };
  if (mapping.plan_topic.empty()) return missing("plan events (plan_topic)");
  for (Feed feed :
       {Feed::kFingerPosition, Feed::kGripperForce, Feed::kGripperPosition,
        Feed::kLaser, Feed::kAudio, Feed::kObjects}) {
    if (mapping.Find(feed) == nullptr) return missing(FeedName(feed));
  }
  if (mapping.Find(Feed::kLaser)->type != kRangeType) {
    return absl::InvalidArgumentError(
        "export-rosbag: the laser must be a sensor_msgs/Range to be written "
        "(a LaserScan's other beams would be made up)");
  }
  return absl::OkStatus();
}

class Writer {
 public:
  Writer(rosbag::Bag& bag, const BridgeMapping& mapping)
      : bag_(bag), mapping_(mapping) {}

  template <typename T>
  void Write(const std::string& topic, int64_t record_ns, const T& message) {
    bag_.write(topic, RosTime(record_ns), message);
    ++written_;
  }
  void Envelope(const std::string& topic, int64_t record_ns, int64_t stamp_ns,
                const std::string& kind, const std::string& body) {
    Write(topic, record_ns, StringMessage(EnvelopeJson(kind, stamp_ns, body)));
  }

  void Raw(const v1::RawSample& sample, int64_t ns) {
    const ros::Time stamp = RosTime(ns);
    switch (sample.kind_case()) {
      case v1::RawSample::kGripper: {
        const v1::GripperReading& g = sample.gripper();
        const InputMapping& finger = *mapping_.Find(Feed::kFingerPosition);
        const InputMapping& force = *mapping_.Find(Feed::kGripperForce);
        const InputMapping& position = *mapping_.Find(Feed::kGripperPosition);
        sensor_msgs::JointState joints;
        joints.header.stamp = stamp;
        joints.name = {finger.joint.empty() ? "gripper" : finger.joint};
        joints.position = {Unmapped(finger, g.finger_position())};
        if (force.type == kJointStateType) {
          if (!force.joint.empty() && force.joint != joints.name[0]) {
            joints.name.push_back(force.joint);
            joints.position.push_back(0);
            joints.effort = {0, Unmapped(force, g.force_n())};
          } else {
            joints.effort = {Unmapped(force, g.force_n())};
          }
        } else {
          geometry_msgs::WrenchStamped wrench;
          wrench.header.stamp = stamp;
          const double f = Unmapped(force, g.force_n());
          (force.component == "x"   ? wrench.wrench.force.x
           : force.component == "y" ? wrench.wrench.force.y
                                    : wrench.wrench.force.z) = f;
          Write(force.topic, ns, wrench);
        }
        const double p[3] = {Unmapped(position, g.position().x()),
                             Unmapped(position, g.position().y()),
                             Unmapped(position, g.position().z())};
        if (position.type == kPointStampedType) {
          geometry_msgs::PointStamped point;
          point.header.stamp = stamp;
          point.point.x = p[0];
          point.point.y = p[1];
          point.point.z = p[2];
          Write(position.topic, ns, point);
        } else {
          geometry_msgs::PoseStamped pose;
          pose.header.stamp = stamp;
          pose.pose.position.x = p[0];
          pose.pose.position.y = p[1];
          pose.pose.position.z = p[2];
          pose.pose.orientation.w = 1;
          Write(position.topic, ns, pose);
        }
        Write(finger.topic, ns, joints);
        break;
      }
      case v1::RawSample::kLaser: {
        const InputMapping& laser = *mapping_.Find(Feed::kLaser);
        sensor_msgs::Range range;
        range.header.stamp = stamp;
        range.radiation_type = sensor_msgs::Range::INFRARED;
        range.min_range = 0;
        range.max_range = 0.8f;
        range.range =
            static_cast<float>(Unmapped(laser, sample.laser().distance_m()));
        Write(laser.topic, ns, range);
        break;
      }
      case v1::RawSample::kAudio:
        Envelope(mapping_.Find(Feed::kAudio)->topic, ns, ns, "audio",
                 ProtoJson(sample.audio()));
        break;
      case v1::RawSample::kObjects:
        Envelope(mapping_.Find(Feed::kObjects)->topic, ns, ns, "objects",
                 ProtoJson(sample.objects()));
        break;
      case v1::RawSample::KIND_NOT_SET:
        break;
    }
  }

  uint64_t written() const { return written_; }

 private:
  rosbag::Bag& bag_;
  const BridgeMapping& mapping_;
  uint64_t written_ = 0;
};

}  // namespace

absl::Status ExportBag(const Dataset& dataset,
                       const std::filesystem::path& dataset_dir,
                       const BridgeMapping& mapping,
                       const std::filesystem::path& bag_path,
                       const BagExportOptions& options, std::string* summary) {
  const InputMapping* fused = mapping.Find(Feed::kObservation);
  if (fused == nullptr) {
    absl::Status s = CheckRawMapping(mapping);
    if (!s.ok()) return s;
  }
  if (!(options.lead_s > 0 && options.gap_s > 2 * options.lead_s &&
        options.first_start_s > options.lead_s)) {
    return absl::InvalidArgumentError(
        "export-rosbag: want lead > 0, gap > 2 * lead and the first start "
        "after the lead");
  }
  // Read every raw stream first: nothing is written for a bad data set.
  std::vector<std::vector<v1::RawSample>> raws(dataset.episodes.size());
  if (fused == nullptr) {
    for (size_t i = 0; i < dataset.episodes.size(); ++i) {
      absl::StatusOr<std::vector<v1::RawSample>> raw = ReadRawStream(
          RawStreamPath(dataset_dir, dataset.episodes[i].info.id()));
      if (!raw.ok()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "export-rosbag: episode ", dataset.episodes[i].info.id(),
            " has no raw streams (make the data set with "
            "`wentwrong simulate --raw`): ",
            std::string(raw.status().message())));
      }
      raws[i] = *std::move(raw);
    }
  }
  try {
    rosbag::Bag bag(bag_path.string(), rosbag::bagmode::Write);
    Writer writer(bag, mapping);
    int64_t start_ns = ToNanos(options.first_start_s);
    const int64_t lead_ns = ToNanos(options.lead_s);
    for (size_t i = 0; i < dataset.episodes.size(); ++i) {
      const Episode& episode = dataset.episodes[i];
      v1::Start start;
      start.set_episode_id(episode.info.id());
      writer.Envelope(mapping.episode_topic, start_ns - lead_ns, start_ns,
                      "start", ProtoJson(start));
      if (!mapping.label_topic.empty()) {
        nlohmann::json label = {{"episode_id", episode.info.id()},
                                {"cause", episode.info.cause()},
                                {"scenario", episode.info.scenario()}};
        if (episode.info.has_onset_t()) {
          label["onset_t"] = episode.info.onset_t();
        }
        writer.Envelope(mapping.label_topic, start_ns - lead_ns, start_ns,
                        "label", label.dump());
      }
      double last_t = 0;
      if (fused != nullptr) {
        for (const v1::EpisodeStep& step : episode.steps) {
          const int64_t ns = start_ns + ToNanos(step.observation().t());
          v1::Observation observation = step.observation();
          observation.clear_t();
          writer.Envelope(fused->topic, ns, ns, "observation",
                          ProtoJson(observation));
          last_t = std::max(last_t, step.observation().t());
        }
      } else {
        // The raw form replay --raw sends: samples and derived plan events.
        for (const v1::EpisodeRequest& request :
             client::RawEpisodeRequests(episode, raws[i])) {
          if (request.has_plan()) {
            const int64_t ns = start_ns + ToNanos(request.plan().t());
            v1::PlanEvent event = request.plan();
            event.clear_t();
            writer.Envelope(mapping.plan_topic, ns, ns, "plan",
                            ProtoJson(event));
            last_t = std::max(last_t, request.plan().t());
          } else if (request.has_raw()) {
            writer.Raw(request.raw(), start_ns + ToNanos(request.raw().t()));
            last_t = std::max(last_t, request.raw().t());
          }
        }
      }
      const int64_t end_ns = start_ns + ToNanos(last_t) + 1'000'000;
      writer.Envelope(mapping.episode_topic, end_ns + lead_ns, end_ns, "end",
                      "{}");
      start_ns = end_ns + ToNanos(options.gap_s);
    }
    bag.close();
    *summary =
        absl::StrCat("wrote ", dataset.episodes.size(), " episodes (",
                     writer.written(), " messages) to ", bag_path.string());
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(bag_path.string(), ": cannot write the bag: ", e.what()));
  }
  return absl::OkStatus();
}

}  // namespace wentwrong::ros_bridge
