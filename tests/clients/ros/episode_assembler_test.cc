// The bridge's ROS-free core: the mapping file, the JSON envelopes and the
// assembly of a robot's messages into an episode's requests.
#include "clients/ros/core/episode_assembler.h"

#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "clients/ros/core/mapping.h"
#include "clients/ros/core/robot_message.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace wentwrong::ros_bridge {
namespace {

using ::testing::HasSubstr;

constexpr int64_t kSec = 1'000'000'000;
constexpr int64_t kStart = 100 * kSec;

constexpr char kMapping[] = R"({
  "episode_topic": "/ep",
  "plan_topic": "/plan",
  "label_topic": "/label",
  "gripper_wait_s": 0.1,
  "reorder_s": 0,
  "inputs": [
    {"topic": "/grip", "type": "sensor_msgs/JointState",
     "feeds": "gripper.finger_position", "joint": "finger", "scale": 1250},
    {"topic": "/wrench", "type": "geometry_msgs/WrenchStamped",
     "feeds": "gripper.force_n", "component": "z"},
    {"topic": "/pose", "type": "geometry_msgs/PointStamped",
     "feeds": "gripper.position"},
    {"topic": "/range", "type": "sensor_msgs/Range",
     "feeds": "laser.distance_m"},
    {"topic": "/audio", "type": "std_msgs/String", "feeds": "audio"},
    {"topic": "/objects", "type": "std_msgs/String", "feeds": "objects"}
  ]})";

BridgeMapping Mapping(const std::string& text = kMapping) {
  absl::StatusOr<BridgeMapping> m = ParseMapping(text, "robot.json");
  EXPECT_TRUE(m.ok()) << m.status();
  return m.ok() ? *m : BridgeMapping();
}

RobotMessage Text(const std::string& topic, const std::string& kind, int64_t ns,
                  const std::string& body) {
  RobotMessage m;
  m.topic = topic;
  m.type = kStringType;
  m.receipt_ns = ns;
  m.text = EnvelopeJson(kind, ns, body);
  return m;
}

RobotMessage Joint(int64_t ns, double finger_m) {
  RobotMessage m;
  m.topic = "/grip";
  m.type = kJointStateType;
  m.stamp_ns = ns;
  m.names = {"other", "finger"};
  m.position = {0.5, finger_m};
  return m;
}

RobotMessage Wrench(int64_t ns, double z) {
  RobotMessage m;
  m.topic = "/wrench";
  m.type = kWrenchStampedType;
  m.stamp_ns = ns;
  m.vec = {3, 4, z};
  return m;
}

RobotMessage Point(int64_t ns, double x) {
  RobotMessage m;
  m.topic = "/pose";
  m.type = kPointStampedType;
  m.stamp_ns = ns;
  m.vec = {x, 0.1, 0.2};
  return m;
}

std::vector<v1::EpisodeRequest> Feed(EpisodeAssembler& a,
                                     const std::vector<RobotMessage>& ms) {
  std::vector<v1::EpisodeRequest> out;
  for (const RobotMessage& m : ms) {
    absl::Status s = a.Handle(m, &out);
    EXPECT_TRUE(s.ok()) << s;
  }
  return out;
}

TEST(MappingTest, ParsesTheExampleAndNamesEveryMistake) {
  const BridgeMapping m = Mapping();
  ASSERT_EQ(m.inputs.size(), 6u);
  EXPECT_TRUE(m.raw());
  EXPECT_EQ(m.Find(Feed::kLaser)->topic, "/range");
  EXPECT_EQ(m.Find(Feed::kFingerPosition)->scale, 1250);

  struct Case {
    std::string text;
    std::string error;
  };
  const std::vector<Case> cases = {
      {"[1]", "robot.json: not a JSON object"},
      {"{", "robot.json: not valid JSON"},
      {R"({"inputs": []})", "robot.json: inputs: an array of at least one"},
      {R"({"inptus": []})", "robot.json: inptus: unknown key"},
      {R"({"inputs": [{"topic": "x", "type": "sensor_msgs/Range",
           "feeds": "laser.distance_m"}]})",
       "inputs[0].topic: \"x\" is not a topic name"},
      {R"({"inputs": [{"topic": "/l", "type": "sensor_msgs/Imu",
           "feeds": "laser.distance_m"}]})",
       "inputs[0].type: \"sensor_msgs/Imu\" cannot feed laser.distance_m "
       "(want sensor_msgs/Range or sensor_msgs/LaserScan)"},
      {R"({"inputs": [{"topic": "/l", "type": "sensor_msgs/Range",
           "feeds": "laser"}]})",
       "inputs[0].feeds: \"laser\" is not a field the bridge feeds"},
      {R"({"inputs": [{"topic": "/l", "type": "sensor_msgs/Range",
           "feeds": "laser.distance_m", "scale": "2"}]})",
       "inputs[0].scale: not a finite number"},
      {R"({"inputs": [{"topic": "/w", "type": "geometry_msgs/WrenchStamped",
           "feeds": "gripper.force_n", "component": "w"}]})",
       "inputs[0].component: \"w\" is not x, y, z or norm"},
      {R"({"inputs": [{"topic": "/w", "type": "geometry_msgs/WrenchStamped",
           "feeds": "gripper.force_n"}]})",
       "gripper.force_n or gripper.position without gripper.finger_position"},
      {R"({"inputs": [
           {"topic": "/l", "type": "sensor_msgs/Range", "feeds": "laser.distance_m"},
           {"topic": "/l2", "type": "sensor_msgs/LaserScan", "feeds": "laser.distance_m"}]})",
       "inputs[1].feeds: laser.distance_m is fed twice"},
      {R"({"inputs": [
           {"topic": "/l", "type": "sensor_msgs/Range", "feeds": "laser.distance_m"},
           {"topic": "/l", "type": "std_msgs/String", "feeds": "audio"}]})",
       "inputs[1].topic: /l is already read by robot.json: inputs[0]"},
      {R"({"inputs": [
           {"topic": "/l", "type": "sensor_msgs/Range", "feeds": "laser.distance_m"},
           {"topic": "/o", "type": "std_msgs/String", "feeds": "observation"}]})",
       "inputs[1].feeds: observation: raw inputs cannot be mixed"},
      {R"({"inputs": [{"topic": "/g", "type": "std_msgs/Float64MultiArray",
           "feeds": "generic"}]})",
       "inputs[0].columns: a generic input needs its column names"},
      {R"({"inputs": [{"topic": "/g", "type": "std_msgs/Float64MultiArray",
           "feeds": "generic", "columns": ["a", "a"]}]})",
       "inputs[0].columns[1]: \"a\" given twice"},
      {R"({"gripper_wait_s": 20, "inputs": [{"topic": "/l",
           "type": "sensor_msgs/Range", "feeds": "laser.distance_m"}]})",
       "gripper_wait_s: must be 0 .. 10 s"},
      {R"({"max_kept_bytes": 0, "inputs": [{"topic": "/l",
           "type": "sensor_msgs/Range", "feeds": "laser.distance_m"}]})",
       "max_kept_bytes: must be an integer >= 1"},
  };
  for (const Case& c : cases) {
    absl::StatusOr<BridgeMapping> parsed = ParseMapping(c.text, "robot.json");
    ASSERT_FALSE(parsed.ok()) << c.text;
    EXPECT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(parsed.status().message(), HasSubstr(c.error)) << c.text;
  }
  EXPECT_EQ(ReadMappingFile("/nonexistent/robot.json").status().code(),
            absl::StatusCode::kNotFound);
}

TEST(EnvelopeTest, RoundTripsAndRefusesWhatIsNotOne) {
  absl::StatusOr<Envelope> e =
      ParseEnvelope(EnvelopeJson("plan", 12 * kSec + 300'000'000, "{}"));
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_EQ(e->kind, "plan");
  EXPECT_EQ(*e->stamp_ns, 12 * kSec + 300'000'000);
  EXPECT_FALSE(ParseEnvelope(R"({"end": {}})")->stamp_ns.has_value());
  for (const auto& [text, error] :
       std::vector<std::pair<std::string, std::string>>{
           {"nope", "not valid JSON"},
           {"[]", "not a JSON object"},
           {R"({"stamp": {"sec": 1}})", "no kind"},
           {R"({"end": {}, "start": {}})", "two kinds"},
           {R"({"stop": {}})", "\"stop\" is not a kind"},
           {R"({"end": 1})", "\"end\": not a JSON object"},
           {R"({"end": {}, "stamp": {"sec": -1}})", "out of range"},
           {R"({"end": {}, "stamp": 5})", "stamp: not"}}) {
    absl::StatusOr<Envelope> bad = ParseEnvelope(text);
    ASSERT_FALSE(bad.ok()) << text;
    EXPECT_THAT(bad.status().message(), HasSubstr(error)) << text;
  }
  // Exact to the nanosecond: 0.3 s after the start is the double 0.3.
  EXPECT_EQ(SecondsBetween(kStart, kStart + 300'000'000), 0.3);
  EXPECT_EQ(ToNanos(0.3), 300'000'000);
}

TEST(EpisodeAssemblerTest, MakesAnEpisodesRequestsFromItsTopics) {
  EpisodeAssembler a(Mapping());
  const std::vector<v1::EpisodeRequest> out = Feed(
      a,
      {Joint(kStart - kSec, 0.01),  // before the start: dropped
       Text("/ep", "start", kStart, R"({"episodeId": "ep1"})"),
       Text("/plan", "plan", kStart + 200'000'000,
            R"({"kind": "KIND_ACTION_START", "action": {"type":
            "ACTION_TYPE_PICK_UP", "phase": 1, "target": "block_a"}})"),
       Text("/audio", "audio", kStart,
            R"({"sampleRateHz": 16000, "channels": 1, "pcm16": "AAABAA=="})"),
       Text("/objects", "objects", kStart + 50'000'000,
            R"({"detections": [{"source": "SOURCE_TEMPLATE", "id": "a"}]})"),
       [] {
         RobotMessage r;
         r.topic = "/range";
         r.type = kRangeType;
         r.stamp_ns = kStart + 11'000'000;
         r.range = std::numeric_limits<double>::infinity();
         r.max_range = 0.8;
         return r;
       }(),
       Joint(kStart + 7'000'000, 0.04), Wrench(kStart + 7'000'000, 2.5),
       Point(kStart + 7'000'000, 0.3),
       Text("/ep", "end", kStart + kSec, "{}")});
  ASSERT_EQ(out.size(), 7u);
  for (size_t i = 0; i < out.size(); ++i) EXPECT_EQ(out[i].seq(), i + 1);
  EXPECT_EQ(out[0].start().episode_id(), "ep1");
  EXPECT_EQ(out[1].plan().t(), 0.2);
  EXPECT_EQ(out[1].plan().action().target(), "block_a");
  EXPECT_EQ(out[2].raw().t(), 0);
  EXPECT_EQ(out[2].raw().audio().pcm16().size(), 4u);
  EXPECT_EQ(out[3].raw().t(), 0.05);
  EXPECT_EQ(out[3].raw().objects().detections(0).id(), "a");
  EXPECT_EQ(out[4].raw().laser().distance_m(), 0.8);  // +inf: no return
  // The gripper reading waited for its force and position.
  const v1::RawSample& g = out[5].raw();
  EXPECT_EQ(g.t(), 0.007);
  EXPECT_DOUBLE_EQ(g.gripper().finger_position(), 50);  // 0.04 m * 1250
  EXPECT_EQ(g.gripper().force_n(), 2.5);
  EXPECT_EQ(g.gripper().position().x(), 0.3);
  EXPECT_TRUE(out[6].has_end());
  EXPECT_FALSE(a.in_episode());
  EXPECT_EQ(a.stats().at("/grip").outside_episode, 1u);
  EXPECT_EQ(a.stats().at("/grip").received, 2u);
}

TEST(EpisodeAssemblerTest, GripperReadingsUseTheValueOfTheirTime) {
  EpisodeAssembler a(Mapping());
  std::vector<v1::EpisodeRequest> out = Feed(
      a, {Text("/ep", "start", kStart, R"({"episodeId": "e"})"),
          Wrench(kStart + 10'000'000, 1), Point(kStart + 10'000'000, 1),
          // Force and position of 20 ms came before the finger's ...
          Wrench(kStart + 20'000'000, 2), Point(kStart + 20'000'000, 2),
          Joint(kStart + 10'000'000, 0.01), Joint(kStart + 20'000'000, 0.02)});
  ASSERT_EQ(out.size(), 3u);
  EXPECT_EQ(out[1].raw().gripper().force_n(), 1);
  EXPECT_EQ(out[2].raw().gripper().force_n(), 2);
  // ... and a reading whose force has not come yet waits for it.
  out = Feed(a, {Joint(kStart + 30'000'000, 0.03)});
  EXPECT_TRUE(out.empty());
  out = Feed(a, {Wrench(kStart + 30'000'000, 3)});
  EXPECT_TRUE(out.empty());  // the position is still missing
  out = Feed(a, {Point(kStart + 31'000'000, 3)});
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].raw().gripper().force_n(), 3);
  EXPECT_EQ(out[0].raw().gripper().position().x(), 2);  // the one of 20 ms
}

TEST(EpisodeAssemblerTest, ASilentGripperTopicDelaysReadingsABoundedTime) {
  EpisodeAssembler a(Mapping());
  std::vector<v1::EpisodeRequest> out =
      Feed(a, {Text("/ep", "start", kStart, R"({"episodeId": "e"})")});
  // No wrench and no pose at all: each reading goes once the finger topic
  // is gripper_wait_s (0.1 s) further on.
  size_t readings = 0;
  for (int k = 0; k < 50; ++k) {
    out = Feed(a, {Joint(kStart + k * 20'000'000, 0.01)});
    readings += out.size();
  }
  EXPECT_EQ(readings, 50u - 6);  // the last 6 are within 0.1 s of the newest
  out.clear();
  ASSERT_TRUE(a.EndNow(&out));
  EXPECT_EQ(out.size(), 6u + 1);  // the rest, then End
  EXPECT_TRUE(out.back().has_end());
  EXPECT_EQ(out.front().raw().gripper().force_n(), 0);
}

TEST(EpisodeAssemblerTest, MalformedMessagesNameTheirTopicAndAreCounted) {
  EpisodeAssembler a(Mapping());
  std::vector<v1::EpisodeRequest> out;
  RobotMessage end = Text("/ep", "end", kStart, "{}");
  absl::Status s = a.Handle(end, &out);
  EXPECT_THAT(s.message(),
              HasSubstr("/ep (std_msgs/String): end without a start"));
  ASSERT_TRUE(
      a.Handle(Text("/ep", "start", kStart, R"({"episodeId": "e"})"), &out)
          .ok());
  out.clear();
  struct Case {
    RobotMessage message;
    std::string error;
  };
  RobotMessage no_joint = Joint(kStart + 1, 0.01);
  no_joint.names = {"a", "b"};
  RobotMessage short_positions = Joint(kStart + 2, 0.01);
  short_positions.position = {0.1};
  RobotMessage nan_range;
  nan_range.topic = "/range";
  nan_range.type = kRangeType;
  nan_range.stamp_ns = kStart + 5;
  nan_range.range = std::nan("");
  RobotMessage bad_json = Text("/audio", "audio", kStart + 6, "{}");
  bad_json.text = "{\"audio\": ";
  const std::vector<Case> cases = {
      {no_joint,
       "/grip (sensor_msgs/JointState): no joint \"finger\" (joints: a, b)"},
      {short_positions, "position has 1 values, no value for joint 1"},
      {nan_range, "/range (sensor_msgs/Range): the value is not a finite"},
      {bad_json, "/audio (std_msgs/String): not valid JSON"},
      {Text("/audio", "objects", kStart + 7, "{}"),
       "\"objects\" on a audio topic"},
      {Text("/audio", "audio", kStart + 8, R"({"sampleRate": 1})"),
       "not a wentwrong.v1.AudioChunk"},
      {Text("/plan", "plan", kStart + 9, R"({"kind": "KIND_NOPE"})"),
       "/plan (std_msgs/String): not a wentwrong.v1.PlanEvent"},
  };
  for (const Case& c : cases) {
    absl::Status handled = a.Handle(c.message, &out);
    EXPECT_EQ(handled.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(handled.message(), HasSubstr(c.error));
  }
  EXPECT_TRUE(out.empty());
  EXPECT_EQ(a.stats().at("/grip").malformed, 2u);
  EXPECT_EQ(a.stats().at("/audio").malformed, 3u);
  // A message older than its topic's newest is refused (time going back).
  ASSERT_TRUE(a.Handle(Wrench(kStart + 50, 1), &out).ok());
  EXPECT_THAT(a.Handle(Wrench(kStart + 40, 1), &out).message(),
              HasSubstr("before the topic's previous message"));
  // The episode goes on.
  EXPECT_TRUE(a.in_episode());
}

TEST(EpisodeAssemblerTest, FusedGenericAndLabelInputs) {
  EpisodeAssembler fused(Mapping(
      R"({"episode_topic": "/ep", "label_topic": "/label", "reorder_s": 0, "inputs": [
      {"topic": "/obs", "type": "std_msgs/String", "feeds": "observation"}]})"));
  std::vector<v1::EpisodeRequest> out =
      Feed(fused, {Text("/ep", "start", kStart, R"({"episodeId": "f"})"),
                   Text("/label", "label", kStart,
                        R"({"episode_id": "f", "cause": "DIS", "onset_t": 1.5,
                "scenario": "pick"})"),
                   Text("/obs", "observation", kStart + 100'000'000,
                        R"({"manipulation": {"laserDistanceM": 0.4}})")});
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[1].observation().t(), 0.1);
  EXPECT_EQ(out[1].observation().manipulation().laser_distance_m(), 0.4);
  ASSERT_EQ(fused.labels().size(), 1u);
  EXPECT_EQ(fused.labels()[0].cause, "DIS");
  EXPECT_EQ(*fused.labels()[0].onset_t, 1.5);
  EXPECT_EQ(fused.labels()[0].scenario, "pick");

  EpisodeAssembler generic(
      Mapping(R"({"episode_topic": "/ep", "reorder_s": 0, "inputs": [
      {"topic": "/g", "type": "std_msgs/Float64MultiArray", "feeds": "generic",
       "columns": ["a", "b"]}]})"));
  RobotMessage g;
  g.topic = "/g";
  g.type = kFloat64ArrayType;
  g.receipt_ns = kStart + kSec;
  g.values = {1, 2};
  out =
      Feed(generic, {Text("/ep", "start", kStart, R"({"episodeId": "g"})"), g});
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[1].observation().t(), 1);
  EXPECT_EQ(out[1].observation().generic().numeric().at("b"), 2);
  g.values = {1};
  g.receipt_ns += 1;
  EXPECT_THAT(generic.Handle(g, &out).message(),
              HasSubstr("data has 1 values, the mapping 2 columns"));
}

TEST(EpisodeAssemblerTest, ReordersTopicsDeliveredOutOfStep) {
  std::string text = kMapping;
  text.replace(text.find("\"reorder_s\": 0"), 14, "\"reorder_s\": 0.25");
  EpisodeAssembler a(Mapping(text));
  RobotMessage laser;
  laser.topic = "/range";
  laser.type = kRangeType;
  laser.range = 0.5;
  std::vector<v1::EpisodeRequest> out =
      Feed(a, {Text("/ep", "start", kStart, R"({"episodeId": "e"})")});
  ASSERT_EQ(out.size(), 1u);
  // Laser readings every 0.1 s, and a plan event of 0.2 s that comes late.
  for (int k = 0; k <= 3; ++k) {
    laser.stamp_ns = kStart + k * 100'000'000;
    std::vector<v1::EpisodeRequest> more = Feed(a, {laser});
    out.insert(out.end(), more.begin(), more.end());
  }
  ASSERT_EQ(out.size(), 2u);  // 0.0: 0.3 - 0.25 s of robot time passed
  std::vector<v1::EpisodeRequest> more =
      Feed(a, {Text("/plan", "plan", kStart + 200'000'000,
                    R"({"kind": "KIND_ACTION_END"})")});
  EXPECT_TRUE(more.empty());
  ASSERT_TRUE(a.EndNow(&more));
  out.insert(out.end(), more.begin(), more.end());
  // In time order, the plan event before the laser of its time.
  ASSERT_EQ(out.size(), 7u);
  std::vector<double> times;
  for (size_t i = 1; i + 1 < out.size(); ++i) {
    EXPECT_EQ(out[i].seq(), i + 1);
    times.push_back(out[i].has_plan() ? out[i].plan().t() : out[i].raw().t());
  }
  EXPECT_THAT(times, ::testing::ElementsAre(0, 0.1, 0.2, 0.2, 0.3));
  EXPECT_TRUE(out[3].has_plan());
  EXPECT_EQ(a.late(), 0u);
}

TEST(EpisodeAssemblerTest, MessagesThatComeBeforeTheirStartAreKept) {
  EpisodeAssembler a(Mapping());
  // The episode topic is delivered after the first samples of its episode.
  std::vector<v1::EpisodeRequest> out =
      Feed(a, {Joint(kStart - 100'000'000, 0.01),  // before the start
               Text("/audio", "audio", kStart,
                    R"({"sampleRateHz": 16000, "channels": 1,
                        "pcm16": "AAABAA=="})"),
               Text("/ep", "start", kStart, R"({"episodeId": "e"})")});
  ASSERT_EQ(out.size(), 2u);
  EXPECT_TRUE(out[1].raw().has_audio());
  EXPECT_EQ(out[1].raw().t(), 0);
  EXPECT_EQ(a.stats().at("/grip").outside_episode, 1u);
  EXPECT_EQ(a.stats().at("/audio").outside_episode, 0u);
  // An envelope's time is its stamp, even when it came before the clock
  // (its receipt time) reached the start.
  RobotMessage early = Text("/objects", "objects", kStart + kSec, "{}");
  early.receipt_ns = kStart - kSec;
  EpisodeAssembler c(Mapping());
  out = Feed(c, {early, Text("/ep", "start", kStart, R"({"episodeId": "e"})")});
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[1].raw().t(), 1);
  // Kept only for a short while: a message 2 s older than the newest is
  // gone by the time a start comes.
  EpisodeAssembler b(Mapping());
  out = Feed(
      b, {Joint(kStart - 2 * kSec, 0.01), Joint(kStart, 0.02),
          Text("/ep", "start", kStart - 2 * kSec, R"({"episodeId": "e"})")});
  EXPECT_EQ(b.stats().at("/grip").outside_episode, 1u);
}

TEST(EpisodeAssemblerTest, ANewStartEndsTheRunningEpisode) {
  EpisodeAssembler a(Mapping());
  std::vector<v1::EpisodeRequest> out =
      Feed(a, {Text("/ep", "start", kStart, R"({"episodeId": "one"})"),
               Joint(kStart + 1, 0.01),
               Text("/ep", "start", kStart + kSec, R"({"episodeId": "two"})")});
  ASSERT_EQ(out.size(), 4u);
  EXPECT_TRUE(out[1].has_raw());  // the pending reading, flushed
  EXPECT_TRUE(out[2].has_end());
  EXPECT_EQ(out[3].start().episode_id(), "two");
  EXPECT_EQ(out[3].seq(), 1u);
  EXPECT_EQ(a.episode_id(), "two");
}

}  // namespace
}  // namespace wentwrong::ros_bridge
