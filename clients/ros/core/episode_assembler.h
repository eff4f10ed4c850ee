// Turns a robot's topic messages (robot_message.h), as the mapping
// (mapping.h) reads them, into the request streams of its episodes
// (service.proto, StreamEpisode): the episode topic's "start" opens one
// (Start, seq 1), the mapped topics give raw samples, observations and plan
// events stamped with their time since the start, and "end" closes it
// (End). No ROS types and no network: the bridge node streams what it
// gives, and import-rosbag keeps it.
//
// Gripper readings are made one per finger-position message. When force or
// position come from other topics, a reading waits until each of them has
// delivered a message stamped at or after its own (the latest one stamped
// at or before it gives the value), or until the finger topic is
// gripper_wait_s (robot time) further on: a silent topic delays readings
// by a bounded amount and is never waited for beyond it.
//
// Topics arrive out of step with each other (each over its own
// connection), so requests are held for reorder_s of robot time (the
// newest message's time) and released in time order, at one time plan
// events first, then audio, gripper, laser and detections: the order
// `wentwrong replay --raw` sends a recorded episode in.
//
// Not thread-safe: one per robot, driven by one thread.
#pragma once

#include <cstdint>
#include <deque>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "clients/ros/core/mapping.h"
#include "clients/ros/core/robot_message.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::ros_bridge {

// Per topic of the mapping (the episode, plan and label topics included).
struct TopicStats {
  uint64_t received = 0;
  uint64_t malformed = 0;        // refused with an error naming the topic
  uint64_t outside_episode = 0;  // before a start, after an end
  int64_t newest_ns = 0;         // the newest message's time
};

// A label from the label topic (import-rosbag).
struct EpisodeLabel {
  std::string episode_id;
  std::string cause;
  std::optional<double> onset_t;
  std::string scenario;  // optional
};

class EpisodeAssembler {
 public:
  explicit EpisodeAssembler(BridgeMapping mapping);

  // Handles one message of `message.topic` and appends the requests it
  // makes (each with its seq) to *out, once the reorder window let them
  // go: nothing, a raw sample, an
  // observation, a plan event; a start appends Start (and, when an episode
  // was running, that episode's pending readings and End first); an end
  // appends the pending gripper readings and End. A message of a topic the
  // mapping does not name is ignored (OK). InvalidArgument, counted as
  // malformed, naming the topic and its type and saying what is wrong
  // (JSON that does not parse, a joint that is not in the JointState, a
  // value that is not finite, an array of the wrong length, an end without
  // a start, a message older than its topic's previous one); nothing is
  // appended then. Messages stamped before the running episode's start,
  // or when none runs (after a short wait for a late start: Keep), are
  // counted as outside_episode and dropped (OK).
  [[nodiscard]] absl::Status Handle(const RobotMessage& message,
                                    std::vector<v1::EpisodeRequest>* out);

  // Ends the running episode now, as an end would (the bridge does this
  // when every topic fell silent); false when none runs.
  bool EndNow(std::vector<v1::EpisodeRequest>* out);

  bool in_episode() const { return in_episode_; }
  // The running (or last) episode's Start.episode_id and start time.
  const std::string& episode_id() const { return episode_id_; }
  int64_t start_ns() const { return start_ns_; }
  const std::map<std::string, TopicStats>& stats() const { return stats_; }
  // Requests of the running (or last) episode that came after the reorder
  // window had let later ones go (sent anyway, out of time order).
  uint64_t late() const { return late_; }
  // Labels seen on the label topic, in order.
  const std::vector<EpisodeLabel>& labels() const { return labels_; }
  const BridgeMapping& mapping() const { return mapping_; }

 private:
  struct Part {  // a gripper input on a topic of its own
    const InputMapping* input = nullptr;
    std::deque<std::pair<int64_t, std::array<double, 3>>> history;
    int64_t newest_ns = -1;
  };
  struct Held {  // a request waiting for the reorder window
    int64_t ns;
    int rank;
    uint64_t arrival;
    v1::EpisodeRequest request;
  };
  struct PendingReading {
    int64_t stamp_ns;
    double finger;
    std::optional<double> force;  // from the finger's own JointState
  };

  // Keeps `m` when no episode runs, else dispatches it.
  absl::Status Route(const InputMapping* input, const RobotMessage& m,
                     std::vector<v1::EpisodeRequest>* out);
  absl::Status Dispatch(const InputMapping* input, const RobotMessage& m,
                        std::vector<v1::EpisodeRequest>* out);
  // Keeps a message that came while no episode runs, for a start that
  // comes after it (topics arrive out of step): those within
  // max(reorder_s, 0.5 s) of the newest, at most 16 MiB; older ones count
  // as outside_episode.
  void Keep(const RobotMessage& m);
  // After a start: handles the kept messages (those before it count as
  // outside_episode).
  void ReplayKept(std::vector<v1::EpisodeRequest>* out);
  absl::Status HandleEpisode(const RobotMessage& m,
                             std::vector<v1::EpisodeRequest>* out);
  absl::Status HandlePlan(const RobotMessage& m,
                          std::vector<v1::EpisodeRequest>* out);
  absl::Status HandleLabel(const RobotMessage& m);
  absl::Status HandleInput(const InputMapping& input, const RobotMessage& m,
                           std::vector<v1::EpisodeRequest>* out);
  absl::Status HandleGripper(const RobotMessage& m,
                             std::vector<v1::EpisodeRequest>* out);
  // Emits the pending readings that may go (all when `all`).
  void ReleaseReadings(bool all, std::vector<v1::EpisodeRequest>* out);
  // Holds a request of time `ns` for the reorder window, then releases
  // what is older than the window (all when `all`), in time order.
  void Hold(int64_t ns, v1::EpisodeRequest request,
            std::vector<v1::EpisodeRequest>* out);
  void Release(bool all, std::vector<v1::EpisodeRequest>* out);
  static int Rank(const v1::EpisodeRequest& request);
  void End(std::vector<v1::EpisodeRequest>* out);
  v1::EpisodeRequest& Next(std::vector<v1::EpisodeRequest>* out);
  double EpisodeTime(int64_t ns) const { return SecondsBetween(start_ns_, ns); }

  const BridgeMapping mapping_;
  const InputMapping* finger_ = nullptr;
  std::map<std::string, Part> parts_;  // by topic: force, position
  std::map<std::string, TopicStats> stats_;
  std::vector<EpisodeLabel> labels_;

  bool in_episode_ = false;
  std::string episode_id_;
  int64_t start_ns_ = 0;
  uint64_t seq_ = 0;
  std::deque<PendingReading> pending_;
  int64_t newest_finger_ns_ = -1;
  std::deque<RobotMessage> kept_;  // while no episode runs
  size_t kept_bytes_ = 0;
  std::vector<Held> held_;  // sorted by (ns, rank, arrival)
  uint64_t arrival_ = 0;
  int64_t newest_ns_ = 0;    // the newest request time of the episode
  int64_t released_ns_ = 0;  // the newest released
  uint64_t late_ = 0;
};

// A value read from `message` for `input` (scale and offset applied):
// the joint's position or effort, the wrench's component, the range (a
// Range's or LaserScan beam's: +inf, no return, is the maximum range;
// -inf, too close, the minimum). InvalidArgument saying what is missing
// or not finite.
[[nodiscard]] absl::StatusOr<double> ReadValue(const InputMapping& input,
                                               const RobotMessage& message);

}  // namespace wentwrong::ros_bridge
