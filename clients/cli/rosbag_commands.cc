// wentwrong export-rosbag and import-rosbag: data sets to and from ROS 1
// bags through the bridge's mapping file (clients/ros/bag/bag.h,
// docs/ros.md). Built when Debian's ROS 1 packages are found.
#include <cstdio>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "clients/cli/commands.h"
#include "clients/ros/bag/bag.h"
#include "common/flags.h"
#include "engine/data/dataset.h"

namespace wentwrong::cli {
namespace {

int Fail(const char* command, const std::string& message, int code = 1) {
  std::fprintf(stderr, "wentwrong %s: %s\n", command, message.c_str());
  return code;
}

// Parses `flags`; returns -1 to go on, or the exit code.
int ParseOrExit(const char* command, FlagSet& flags, const Args& args) {
  const absl::Status parsed = flags.Parse(args);
  if (flags.help_requested()) {
    std::printf("%s", flags.Usage().c_str());
    return 0;
  }
  if (!parsed.ok()) {
    std::fprintf(stderr, "wentwrong %s: %s\n\n%s", command,
                 std::string(parsed.message()).c_str(), flags.Usage().c_str());
    return 2;
  }
  return -1;
}

}  // namespace

int RunExportRosbag(const Args& args) {
  std::string data, map, out;
  ros_bridge::BagExportOptions options;
  FlagSet flags(
      "wentwrong export-rosbag --data DIR --map MAPPING --out FILE.bag");
  flags.AddString("data", &data,
                  "data set folder (raw/<id>.rawpb for a raw mapping: "
                  "`wentwrong simulate --raw`)");
  flags.AddString("map", &map, "the bridge's mapping file (docs/ros.md)");
  flags.AddString("out", &out, "the bag to write");
  flags.AddDouble("first-start", &options.first_start_s,
                  "ROS time of the first episode's start, s");
  flags.AddDouble("gap", &options.gap_s, "seconds between episodes");
  flags.Require("data");
  flags.Require("map");
  flags.Require("out");
  if (int code = ParseOrExit("export-rosbag", flags, args); code >= 0) {
    return code;
  }
  absl::StatusOr<ros_bridge::BridgeMapping> mapping =
      ros_bridge::ReadMappingFile(map);
  if (!mapping.ok()) return Fail("export-rosbag", mapping.status().ToString());
  absl::StatusOr<Dataset> dataset = ReadDataset(data);
  if (!dataset.ok()) return Fail("export-rosbag", dataset.status().ToString());
  std::string summary;
  absl::Status s =
      ros_bridge::ExportBag(*dataset, data, *mapping, out, options, &summary);
  if (!s.ok()) return Fail("export-rosbag", s.ToString());
  std::printf("%s\n", summary.c_str());
  return 0;
}

int RunImportRosbag(const Args& args) {
  std::string bag, map, out, labels, sound, classes = "SAFE,LOC,DIS,UNB";
  ros_bridge::BagImportOptions options;
  FlagSet flags(
      "wentwrong import-rosbag --bag FILE --map MAPPING --out DIR "
      "[--labels CSV]");
  flags.AddString("bag", &bag, "the bag to read");
  flags.AddString("map", &map, "the bridge's mapping file (docs/ros.md)");
  flags.AddString("out", &out, "folder to write the data set to");
  flags.AddString("labels", &labels,
                  "CSV episode_id,cause,onset_t[,scenario] (default: the "
                  "mapping's label_topic)");
  flags.AddString("classes", &classes,
                  "comma-separated classes, the safe one first");
  flags.AddString("sound", &sound,
                  "sound classifier bundle (a model set's sound.pb) for a "
                  "raw bag's audio (default: every tick NO_SOUND)");
  flags.AddString("name", &options.name, "data set name (dataset.json)");
  flags.Require("bag");
  flags.Require("map");
  flags.Require("out");
  if (int code = ParseOrExit("import-rosbag", flags, args); code >= 0) {
    return code;
  }
  options.labels_csv = labels;
  options.sound_bundle = sound;
  options.classes = absl::StrSplit(classes, ',', absl::SkipEmpty());
  options.source =
      absl::StrCat("wentwrong import-rosbag --bag ", bag, " --map ", map);
  absl::StatusOr<ros_bridge::BridgeMapping> mapping =
      ros_bridge::ReadMappingFile(map);
  if (!mapping.ok()) return Fail("import-rosbag", mapping.status().ToString());
  std::string summary;
  absl::Status s = ros_bridge::ImportBag(bag, *mapping, options, out, &summary);
  if (!s.ok()) return Fail("import-rosbag", s.ToString());
  std::printf("%s\n", summary.c_str());
  return 0;
}

}  // namespace wentwrong::cli
