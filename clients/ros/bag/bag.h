// Episodes to and from ROS 1 bags (Debian's librosbag), through the
// bridge's mapping (core/mapping.h): `wentwrong export-rosbag` writes a
// data set's episodes as the topics a robot would have published, and
// `wentwrong import-rosbag` reads a bag into a data set (docs/ros.md).
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "clients/ros/core/episode_assembler.h"
#include "clients/ros/core/mapping.h"
#include "engine/data/dataset.h"
#include "wentwrong/v1/raw.pb.h"

namespace wentwrong::ros_bridge {

struct BagExportOptions {
  // ROS time of the first episode's start, s. Default 100.
  double first_start_s = 100;
  // Between one episode's end and the next one's start, s. Default 2.
  double gap_s = 2;
  // The start is recorded this long before its stamp and the end this long
  // after its own, s, so that a player delivers them before and after the
  // episode's other topics whatever the order topics arrive in. Default
  // 0.5 (must be below gap_s / 2).
  double lead_s = 0.5;
};

// Writes `dataset`'s episodes to the bag `bag` on `mapping`'s topics: per
// episode a start on the episode topic (Start.episode_id the episode's id),
// its label on the label topic (if the mapping has one), and then either
// (a raw mapping) its raw samples (raw/<id>.rawpb under `dataset_dir`) as a
// JointState of the finger position and force (the force must be that
// JointState's effort or a WrenchStamped), a PointStamped or PoseStamped of
// the gripper's position, a Range of the laser and JSON envelopes of the
// audio and the detections, with the plan events that the recorded actions
// give (PlanEventsBetween) on the plan topic; or (an observation mapping)
// its fused observations as envelopes; then an end. Stamps are the
// sample's time since the start, to the nanosecond. InvalidArgument
// naming what the mapping lacks for it (no plan topic, a feed without an
// input, a LaserScan laser) or an episode without raw streams; an error
// naming the bag when it cannot be written. *summary says what was
// written.
[[nodiscard]] absl::Status ExportBag(const Dataset& dataset,
                                     const std::filesystem::path& dataset_dir,
                                     const BridgeMapping& mapping,
                                     const std::filesystem::path& bag,
                                     const BagExportOptions& options,
                                     std::string* summary);

// One episode read from a bag: its requests as the bridge would send them
// (Start first, End last).
struct BagEpisode {
  std::string id;
  std::vector<v1::EpisodeRequest> requests;
};

// Reads every episode of `bag` through `mapping` (the assembler the
// bridge uses); with `labels`, the label topic's labels too (the topic is
// then required). InvalidArgument naming the bag for a file that is not a
// bag; naming the topic for a mapped topic the bag does not hold, and the
// topic and message type for a message of a type the mapping does not
// read there or a malformed message (with its time).
[[nodiscard]] absl::StatusOr<std::vector<BagEpisode>> ReadBagEpisodes(
    const std::filesystem::path& bag, const BridgeMapping& mapping,
    std::vector<EpisodeLabel>* labels = nullptr);

struct BagImportOptions {
  // A CSV of labels: a header line "episode_id,cause,onset_t", then one
  // line per episode (onset_t empty for a safe one). Empty: the labels come
  // from the mapping's label topic. Required when the mapping has none.
  std::filesystem::path labels_csv;
  // The classes; the first is the safe one. Default SAFE, LOC, DIS, UNB
  // (the paper's).
  std::vector<std::string> classes = {"SAFE", "LOC", "DIS", "UNB"};
  // A raw mapping's observations are fused as wentwrongd fuses them
  // (engine/fusion RawFusion); this sound classifier bundle (sound.pb of a
  // model set) classifies the audio. Empty: every tick's sound is
  // NO_SOUND.
  std::filesystem::path sound_bundle;
  // dataset.json's name and source.
  std::string name = "rosbag";
  std::string source;
};

// import-rosbag: the bag's episodes as a data set in `out`: manifest,
// episodes/<id>.jsonl (the fused observations: the bag's own for an
// observation mapping, fused for a raw one; generic ones for a generic
// mapping) labelled from the cause's onset on, and for a raw mapping
// raw/<id>.rawpb. InvalidArgument naming the file and line of a bad CSV,
// an episode without a label or a label without an episode, a cause not
// among the classes; ReadBagEpisodes' errors.
[[nodiscard]] absl::Status ImportBag(const std::filesystem::path& bag,
                                     const BridgeMapping& mapping,
                                     const BagImportOptions& options,
                                     const std::filesystem::path& out,
                                     std::string* summary);

}  // namespace wentwrong::ros_bridge
