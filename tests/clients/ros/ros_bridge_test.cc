// wentwrong-ros-bridge end to end: a real rosmaster on a free port, a bag
// made from simulated raw streams (wentwrong export-rosbag) played with
// `rosbag play --clock` (use_sim_time), the bridge streaming to real
// wentwrongd processes; its verdicts on /wentwrong/identification must be
// the ones `wentwrong replay --raw` gets for the same episodes.
#include <signal.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "clients/cpp/episode_requests.h"
#include "clients/cpp/resilient_stream.h"
#include "engine/data/dataset.h"
#include "engine/data/raw_stream.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/json_util.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "tests/clients/cli/command_runner.h"
#include "tests/clients/cpp/server_process.h"
#include "tests/clients/ros/ros_test_util.h"
#include "tests/service/test_models.h"

namespace wentwrong::ros_bridge {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;
using testing::Child;
using ::testing::HasSubstr;
using testing::TopicLines;
using testing::WaitFor;

// An episode's identifications: the detection's (if any), then End's.
using Verdicts = std::map<std::string, std::vector<v1::Identification>>;

std::string Bin(const std::string& name) {
  return (cli::testing::BinDir() / name).string();
}

std::string ExampleMapping() {
  return (cli::testing::SourceDir() /
          "clients/ros/examples/baxter_mapping.json")
      .string();
}

class RosBridgeTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scratch_ = new fs::path(fs::temp_directory_path() /
                            absl::StrCat("ww_ros_bridge_", ::getpid()));
    fs::remove_all(*scratch_);
    fs::create_directories(*scratch_);
    data_ = new fs::path(*scratch_ / "sim");
    bag_ = new fs::path(*scratch_ / "sim.bag");
    master_ = new testing::RosMaster();
    server_ = new client::testing::ServerProcess();
    // Two episodes of simulated raw streams (LOC and DIS, about 28 s of
    // robot time), as a bag.
    auto run = [](const std::vector<std::string>& argv) {
      testing::RunResult r = testing::Run(argv, {}, *scratch_);
      ASSERT_EQ(r.exit_code, 0) << r.output;
    };
    run({Bin("wentwrong"), "simulate", "--out", data_->string(), "--raw",
         "--seed", "11", "--episodes-dis", "1", "--episodes-loc", "1",
         "--episodes-tower", "0", "--safe", "0"});
    run({Bin("wentwrong"), "export-rosbag", "--data", data_->string(), "--map",
         ExampleMapping(), "--out", bag_->string()});
    // The bridge's mapping: the example, with a reorder window for a bag
    // played at 10 times its speed on a loaded machine (topics a few tens
    // of milliseconds out of step are most of a second of robot time).
    Json mapping = Json::parse(cli::testing::Slurp(ExampleMapping()));
    mapping["reorder_s"] = 1.5;
    bridge_mapping_ = new fs::path(*scratch_ / "bridge_mapping.json");
    std::ofstream(*bridge_mapping_) << mapping.dump(2);
    absl::Status s = master_->Start(*scratch_);
    ASSERT_TRUE(s.ok()) << s;
    s = server_->Start(wentwrong::testing::TestModelRoot(), *scratch_ / ".");
    ASSERT_TRUE(s.ok()) << s;
    // The episodes as the bag holds them (sensor_msgs/Range carries the
    // laser as a float32): what import-rosbag reads from it.
    run({Bin("wentwrong"), "import-rosbag", "--bag", bag_->string(), "--map",
         ExampleMapping(), "--out", (*scratch_ / "imported").string()});
    reference_ =
        new Verdicts(ReplayRaw(*scratch_ / "imported", server_->address()));
    simulated_ = new Verdicts(ReplayRaw(*data_, server_->address()));
  }
  static void TearDownTestSuite() {
    delete server_;
    master_->Stop();
    delete master_;
    delete reference_;
    delete simulated_;
    fs::remove_all(*scratch_);
    delete scratch_;
    delete data_;
    delete bag_;
    delete bridge_mapping_;
  }
  void SetUp() override {
    ASSERT_NE(reference_, nullptr);
    ASSERT_EQ(reference_->size(), 2u);
    ASSERT_EQ(simulated_->size(), 2u);
  }

  // What `wentwrong replay --raw` gets: each episode's raw form
  // (RawEpisodeRequests, one batch per tick) through the resilient client.
  static Verdicts ReplayRaw(const fs::path& data, const std::string& server) {
    Verdicts verdicts;
    absl::StatusOr<Dataset> dataset = ReadDataset(data);
    EXPECT_TRUE(dataset.ok()) << dataset.status();
    if (!dataset.ok()) return verdicts;
    client::EpisodeRequestOptions options;
    options.raw_batch_seconds = client::kRawBatchSeconds;
    client::RetryOptions retry;
    retry.targets = {server};
    for (const Episode& e : dataset->episodes) {
      absl::StatusOr<std::vector<v1::RawSample>> raw =
          ReadRawStream(RawStreamPath(data, e.info.id()));
      EXPECT_TRUE(raw.ok()) << raw.status();
      if (!raw.ok()) continue;
      absl::StatusOr<client::ResilientAnswers> answers =
          client::StreamEpisodeResilient(
              client::RawEpisodeRequests(e, *raw, options), {}, retry);
      EXPECT_TRUE(answers.ok() && answers->answers.status.ok());
      if (answers.ok()) {
        verdicts[e.info.id()] = answers->answers.identifications;
      }
    }
    return verdicts;
  }

  // Starts the recorder of the bridge's topics and the bridge with `params`
  // (ROS private parameters, "_name:=value").
  void StartBridge(const std::vector<std::string>& params,
                   const std::string& name) {
    lines_ = *scratch_ / (name + ".lines");
    ASSERT_TRUE(recorder_
                    .Start({Bin("../tests/ros_topic_lines"), "--out",
                            lines_.string(), "/wentwrong/identification",
                            "/wentwrong/status", "/wentwrong/step"},
                           master_->env(), *scratch_ / (name + ".rec.log"))
                    .ok());
    std::vector<std::string> argv = {
        Bin("wentwrong-ros-bridge"),
        absl::StrCat("_mapping:=", bridge_mapping_->string()),
        "_connect_timeout:=2",
        absl::StrCat("_requests_log:=",
                     (*scratch_ / (name + ".requests")).string())};
    for (const std::string& p : params) argv.push_back(p);
    ASSERT_TRUE(
        bridge_.Start(argv, master_->env(), *scratch_ / (name + ".log")).ok());
    ASSERT_TRUE(
        WaitFor([&] { return absl::StrContains(bridge_.log(), "ready:"); },
                std::chrono::seconds(20)))
        << bridge_.log();
    // Let the recorder connect to the bridge's publishers.
    std::this_thread::sleep_for(std::chrono::milliseconds(700));
  }

  // `rosbag play --clock` of the test bag at `rate` times real time, in the
  // background.
  void Play(Child& player, double rate) {
    ASSERT_TRUE(player
                    .Start({"rosbag", "play", "--clock", "-q", "-d", "1", "-r",
                            absl::StrCat(rate), bag_->string()},
                           master_->env(), *scratch_ / "play.log")
                    .ok());
  }

  std::vector<Json> Status() const {
    std::vector<Json> out;
    for (const auto& [topic, data] : TopicLines(lines_)) {
      if (topic == "/wentwrong/status") out.push_back(Json::parse(data));
    }
    return out;
  }
  size_t Count(const std::string& event) const {
    size_t n = 0;
    for (const Json& j : Status()) n += j["event"] == event;
    return n;
  }
  bool WaitForEnded(size_t n) {
    return WaitFor([&] { return Count("episode_ended") >= n; },
                   std::chrono::seconds(90));
  }

  Verdicts Published() const {
    Verdicts out;
    for (const auto& [topic, data] : TopicLines(lines_)) {
      if (topic != "/wentwrong/identification") continue;
      const Json j = Json::parse(data);
      v1::Identification id;
      EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(
                      j["identification"].dump(), &id)
                      .ok())
          << data;
      out[j["episode_id"].get<std::string>()].push_back(id);
    }
    return out;
  }

  // Exactly the same verdicts, or (`confidence_margin` > 0) the same but
  // for each engine's confidence, which may differ by that much.
  static void ExpectSameVerdicts(const Verdicts& got, const Verdicts& want,
                                 double confidence_margin = 0) {
    ASSERT_EQ(got.size(), want.size());
    for (const auto& [id, ids] : want) {
      auto found = got.find(id);
      ASSERT_NE(found, got.end()) << id;
      ASSERT_EQ(found->second.size(), ids.size()) << id;
      for (size_t i = 0; i < ids.size(); ++i) {
        google::protobuf::util::MessageDifferencer diff;
        std::string report;
        diff.ReportDifferencesToString(&report);
        v1::Identification a = found->second[i];
        v1::Identification b = ids[i];
        if (confidence_margin > 0) {
          ASSERT_EQ(a.verdicts_size(), b.verdicts_size());
          for (int v = 0; v < a.verdicts_size(); ++v) {
            EXPECT_NEAR(a.verdicts(v).confidence(), b.verdicts(v).confidence(),
                        confidence_margin)
                << id << " " << a.verdicts(v).engine();
            a.mutable_verdicts(v)->clear_confidence();
            b.mutable_verdicts(v)->clear_confidence();
          }
        }
        EXPECT_TRUE(diff.Compare(a, b))
            << id << " identification " << i << ": " << report;
      }
    }
  }

  static fs::path* scratch_;
  static fs::path* data_;
  static fs::path* bag_;
  static fs::path* bridge_mapping_;
  static testing::RosMaster* master_;
  static client::testing::ServerProcess* server_;
  static Verdicts* reference_;  // replay --raw of the bag's episodes
  static Verdicts* simulated_;  // replay --raw of the simulator's
  Child bridge_, recorder_;
  fs::path lines_;
};
fs::path* RosBridgeTest::scratch_ = nullptr;
fs::path* RosBridgeTest::data_ = nullptr;
fs::path* RosBridgeTest::bag_ = nullptr;
fs::path* RosBridgeTest::bridge_mapping_ = nullptr;
testing::RosMaster* RosBridgeTest::master_ = nullptr;
client::testing::ServerProcess* RosBridgeTest::server_ = nullptr;
Verdicts* RosBridgeTest::reference_ = nullptr;
Verdicts* RosBridgeTest::simulated_ = nullptr;

TEST_F(RosBridgeTest, VerdictsOfAPlayedBagEqualReplayRaw) {
  StartBridge({absl::StrCat("_servers:=", server_->address())}, "plain");
  Child player;
  Play(player, 10);
  ASSERT_TRUE(WaitForEnded(2)) << bridge_.log();
  EXPECT_EQ(player.Wait(std::chrono::seconds(30)), 0) << player.log();
  EXPECT_EQ(bridge_.Stop(), 0);
  recorder_.Stop();
  for (const Json& j : Status()) {
    EXPECT_NE(j["event"], "malformed") << j;
    EXPECT_NE(j["event"], "request_error") << j;
    if (j["event"] == "episode_ended") {
      EXPECT_TRUE(j["ok"].get<bool>()) << j;
      // Every request went in time order.
      EXPECT_EQ(j["late"], 0) << j;
    }
  }
  ExpectSameVerdicts(Published(), *reference_);
  // The simulator's own raw streams give the same causes, onsets, votes,
  // detections and evidence; only the laser's float32 in the bag moves the
  // engines' confidences a little.
  ExpectSameVerdicts(Published(), *simulated_, 0.02);
  // Every step was published too, numbered from 0.
  size_t steps = 0;
  for (const auto& [topic, data] : TopicLines(lines_)) {
    if (topic == "/wentwrong/step") ++steps;
  }
  EXPECT_GT(steps, 250u);
}

TEST_F(RosBridgeTest, ResumesOnASecondServerWhenTheFirstIsKilled) {
  client::testing::ServerProcess doomed;
  const fs::path doomed_dir = *scratch_ / "doomed";
  fs::create_directories(doomed_dir);
  ASSERT_TRUE(
      doomed.Start(wentwrong::testing::TestModelRoot(), doomed_dir).ok());
  StartBridge(
      {absl::StrCat("_servers:=", doomed.address(), ",", server_->address())},
      "failover");
  Child player;
  Play(player, 5);
  // Kill the first server in the middle of the second episode.
  ASSERT_TRUE(WaitFor(
      [&] {
        for (const auto& [topic, data] : TopicLines(lines_)) {
          if (topic == "/wentwrong/step" &&
              absl::StrContains(data, "\"ep002-") &&
              absl::StrContains(data, "\"step\":40,")) {
            return true;
          }
        }
        return false;
      },
      std::chrono::seconds(60)))
      << bridge_.log();
  ::kill(doomed.pid(), SIGKILL);
  ASSERT_TRUE(WaitForEnded(2)) << bridge_.log();
  EXPECT_EQ(bridge_.Stop(), 0);
  recorder_.Stop();
  bool resumed = false;
  for (const Json& j : Status()) {
    if (j["event"] != "episode_ended") continue;
    EXPECT_TRUE(j["ok"].get<bool>()) << j;
    if (absl::StartsWith(j["episode_id"].get<std::string>(), "ep002-")) {
      resumed = j["attempts"].get<int>() >= 2 &&
                j["targets"].back() == server_->address();
    }
  }
  EXPECT_TRUE(resumed) << bridge_.log();
  ExpectSameVerdicts(Published(), *reference_);
}

TEST_F(RosBridgeTest, SilentTopicsAndMalformedMessagesAreReported) {
  // The mapping reads the force from a wrench topic the bag does not have.
  Json mapping = Json::parse(cli::testing::Slurp(*bridge_mapping_));
  mapping["inputs"][1] = {{"topic", "/robot/left_gripper/wrench"},
                          {"type", "geometry_msgs/WrenchStamped"},
                          {"feeds", "gripper.force_n"}};
  const fs::path silent = *scratch_ / "silent_mapping.json";
  std::ofstream(silent) << mapping.dump(2);
  StartBridge({absl::StrCat("_servers:=", server_->address()),
               absl::StrCat("_mapping:=", silent.string()), "_stale_after:=0.5",
               "_idle_end:=1"},
              "silent");
  Child player;
  Play(player, 10);
  // Reported, and not waited for: both episodes end with a verdict.
  ASSERT_TRUE(WaitForEnded(2)) << bridge_.log();
  EXPECT_GE(Count("stale_topic"), 1u);
  bool named = false;
  for (const Json& j : Status()) {
    named |= j["event"] == "stale_topic" &&
             j["topic"] == "/robot/left_gripper/wrench";
  }
  EXPECT_TRUE(named);
  EXPECT_EQ(Published().size(), 2u);
  // A malformed message is counted and logged with its topic.
  testing::RunResult published =
      testing::Run({Bin("../tests/ros_topic_lines"), "--publish",
                    "/wentwrong/episode", "{\"start\": 5}"},
                   master_->env(), *scratch_);
  EXPECT_EQ(published.exit_code, 0) << published.output;
  ASSERT_TRUE(WaitFor([&] { return Count("malformed") >= 1; },
                      std::chrono::seconds(10)));
  for (const Json& j : Status()) {
    if (j["event"] != "malformed") continue;
    EXPECT_EQ(j["topic"], "/wentwrong/episode");
    EXPECT_EQ(j["count"], 1);
    EXPECT_THAT(j["message"].get<std::string>(),
                HasSubstr("\"start\": not a JSON object"));
  }
  // An episode whose topics all stay silent is ended, not waited on.
  testing::RunResult started = testing::Run(
      {Bin("../tests/ros_topic_lines"), "--publish", "/wentwrong/episode",
       R"({"stamp": {"sec": 500}, "start": {"episodeId": "silent"}})"},
      master_->env(), *scratch_);
  EXPECT_EQ(started.exit_code, 0) << started.output;
  ASSERT_TRUE(WaitFor([&] { return Count("episode_idle_end") >= 1; },
                      std::chrono::seconds(20)))
      << bridge_.log();
  ASSERT_TRUE(WaitForEnded(3));
  EXPECT_EQ(bridge_.Stop(), 0);
  EXPECT_THAT(bridge_.log(), HasSubstr("/wentwrong/episode"));
  EXPECT_THAT(bridge_.log(), HasSubstr("/robot/left_gripper/wrench"));
}

}  // namespace
}  // namespace wentwrong::ros_bridge
