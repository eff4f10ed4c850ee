// wentwrong export-rosbag and import-rosbag end to end: simulated data sets
// through real bags (Debian's librosbag, and its Python API for bags the
// exporter would never write) and back, with the errors naming the topic
// and the message.
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "engine/data/dataset.h"
#include "engine/data/raw_stream.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "tests/clients/cli/command_runner.h"

namespace wentwrong {
namespace {

namespace fs = std::filesystem;
using cli::testing::CommandResult;
using cli::testing::RunWentwrong;
using Json = nlohmann::json;
using ::testing::HasSubstr;

std::string Q(const fs::path& p) { return absl::StrCat("'", p.string(), "'"); }

std::string ExampleMapping() {
  return Q(cli::testing::SourceDir() /
           "clients/ros/examples/baxter_mapping.json");
}

class RosbagImportTest : public ::testing::Test {
 protected:
  void SetUp() override { scratch_ = cli::testing::ScratchDir(); }
  void TearDown() override { fs::remove_all(scratch_); }

  CommandResult Run(const std::string& args) {
    return RunWentwrong(args, scratch_);
  }
  void Ok(const std::string& args) {
    const CommandResult r = Run(args);
    ASSERT_EQ(r.exit_code, 0) << args << "\n" << r.out << r.err;
  }
  fs::path Write(const std::string& name, const std::string& text) {
    const fs::path p = scratch_ / name;
    std::ofstream(p) << text;
    return p;
  }
  // Writes a bag with Debian's rosbag Python API: `messages` is Python
  // code calling w(topic, message, seconds).
  fs::path PythonBag(const std::string& name, const std::string& messages) {
    const fs::path bag = scratch_ / name;
    const fs::path script = Write(
        name + ".py",
        absl::StrCat(
            "import rosbag, rospy\n"
            "from std_msgs.msg import String, Int32\n"
            "b = rosbag.Bag('",
            bag.string(),
            "', 'w')\n"
            "def w(topic, m, t): b.write(topic, m, rospy.Time.from_sec(t))\n",
            messages, "\nb.close()\n"));
    const int rc =
        std::system(absl::StrCat("/usr/bin/python3 ", Q(script)).c_str());
    EXPECT_EQ(rc, 0);
    return bag;
  }

  fs::path scratch_;
};

// Eval's results without what depends on the run (times) or on the data
// set's name.
Json Comparable(Json j) {
  if (j.is_object()) {
    Json out = Json::object();
    for (auto& [k, v] : j.items()) {
      if (k.find("seconds") != std::string::npos || k == "data") continue;
      out[k] = Comparable(v);
    }
    return out;
  }
  if (j.is_array()) {
    for (Json& v : j) v = Comparable(v);
  }
  return j;
}

TEST_F(RosbagImportTest, AFusedBagImportsAsTheSimulatorsDataSetAndEvaluatesSo) {
  const fs::path sim = scratch_ / "sim";
  Ok(absl::StrCat("simulate --out ", Q(sim),
                  " --seed 5 --episodes-dis 3 --episodes-loc 3 "
                  "--episodes-tower 2 --safe 1 --safe-scenarios push,pick"));
  const fs::path map = Write("fused.json", R"({
      "episode_topic": "/wentwrong/episode", "label_topic": "/wentwrong/label",
      "inputs": [{"topic": "/robot/observation", "type": "std_msgs/String",
                  "feeds": "observation"}]})");
  Ok(absl::StrCat("export-rosbag --data ", Q(sim), " --map ", Q(map), " --out ",
                  Q(scratch_ / "fused.bag")));
  Ok(absl::StrCat("import-rosbag --bag ", Q(scratch_ / "fused.bag"), " --map ",
                  Q(map), " --out ", Q(scratch_ / "imported")));
  absl::StatusOr<Dataset> a = ReadDataset(sim);
  absl::StatusOr<Dataset> b = ReadDataset(scratch_ / "imported");
  ASSERT_TRUE(a.ok() && b.ok()) << a.status() << b.status();
  ASSERT_EQ(a->episodes.size(), b->episodes.size());
  for (size_t i = 0; i < a->episodes.size(); ++i) {
    const Episode& x = a->episodes[i];
    const Episode& y = b->episodes[i];
    EXPECT_EQ(x.info.id(), y.info.id());
    EXPECT_EQ(x.info.cause(), y.info.cause());
    EXPECT_EQ(x.info.scenario(), y.info.scenario());
    EXPECT_EQ(x.info.onset_t(), y.info.onset_t());
    EXPECT_EQ(x.info.onset_step(), y.info.onset_step());
    ASSERT_EQ(x.steps.size(), y.steps.size()) << x.info.id();
    for (size_t s = 0; s < x.steps.size(); ++s) {
      ASSERT_TRUE(google::protobuf::util::MessageDifferencer::Equals(
          x.steps[s], y.steps[s]))
          << x.info.id() << " step " << s;
    }
  }
  // So eval finds the same, figure for figure.
  const std::string flags =
      " --engines hmm,crf-arow --splits 2 --quiet --detector-states 2";
  Ok(absl::StrCat("eval --data ", Q(sim), " --out ", Q(scratch_ / "eval_sim"),
                  flags));
  Ok(absl::StrCat("eval --data ", Q(scratch_ / "imported"), " --out ",
                  Q(scratch_ / "eval_bag"), flags));
  const Json ja =
      Json::parse(cli::testing::Slurp(scratch_ / "eval_sim" / "results.json"));
  const Json jb =
      Json::parse(cli::testing::Slurp(scratch_ / "eval_bag" / "results.json"));
  ASSERT_TRUE(ja.contains("engines"));
  EXPECT_EQ(Comparable(ja), Comparable(jb));
}

TEST_F(RosbagImportTest, ARawBagKeepsItsRawStreamsAndLabels) {
  const fs::path sim = scratch_ / "sim";
  Ok(absl::StrCat("simulate --out ", Q(sim),
                  " --raw --seed 11 --episodes-dis 1 --episodes-loc 1 "
                  "--episodes-tower 0 --safe 0"));
  const fs::path bag = scratch_ / "raw.bag";
  Ok(absl::StrCat("export-rosbag --data ", Q(sim), " --map ", ExampleMapping(),
                  " --out ", Q(bag)));
  // Labels from the bag's label topic, and from a CSV.
  Ok(absl::StrCat("import-rosbag --bag ", Q(bag), " --map ", ExampleMapping(),
                  " --out ", Q(scratch_ / "from_topic")));
  absl::StatusOr<Dataset> original = ReadDataset(sim);
  ASSERT_TRUE(original.ok()) << original.status();
  std::string csv = "episode_id,cause,onset_t,scenario\n";
  for (const Episode& e : original->episodes) {
    absl::StrAppend(&csv, e.info.id(), ",", e.info.cause(), ",",
                    e.info.onset_t(), ",", e.info.scenario(), "\n");
  }
  Ok(absl::StrCat("import-rosbag --bag ", Q(bag), " --map ", ExampleMapping(),
                  " --labels ", Q(Write("labels.csv", csv)), " --out ",
                  Q(scratch_ / "from_csv")));
  for (const char* form : {"from_topic", "from_csv"}) {
    absl::StatusOr<Dataset> imported = ReadDataset(scratch_ / form);
    ASSERT_TRUE(imported.ok()) << imported.status();
    ASSERT_EQ(imported->episodes.size(), 2u);
    for (size_t i = 0; i < 2; ++i) {
      const Episode& x = original->episodes[i];
      const Episode& y = imported->episodes[i];
      EXPECT_EQ(x.info.id(), y.info.id()) << form;
      EXPECT_EQ(x.info.cause(), y.info.cause()) << form;
      EXPECT_EQ(x.info.onset_t(), y.info.onset_t()) << form;
      EXPECT_EQ(x.info.onset_step(), y.info.onset_step()) << form;
      EXPECT_EQ(x.info.scenario(), y.info.scenario()) << form;
      // The raw streams as recorded: times to the nanosecond, the laser
      // to float32 (sensor_msgs/Range), the rest exactly or to a rounding.
      absl::StatusOr<std::vector<v1::RawSample>> rx =
          ReadRawStream(RawStreamPath(sim, x.info.id()));
      absl::StatusOr<std::vector<v1::RawSample>> ry =
          ReadRawStream(RawStreamPath(scratch_ / form, y.info.id()));
      ASSERT_TRUE(rx.ok() && ry.ok());
      // Sensor by sensor: samples of two sensors a rounding apart may be
      // a tie in nanoseconds, which puts audio first.
      auto by_kind = [](const std::vector<v1::RawSample>& all, int kind) {
        std::vector<v1::RawSample> out;
        for (const v1::RawSample& r : all) {
          if (r.kind_case() == kind) out.push_back(r);
        }
        return out;
      };
      ASSERT_EQ(rx->size(), ry->size());
      for (int kind : {v1::RawSample::kAudio, v1::RawSample::kGripper,
                       v1::RawSample::kLaser, v1::RawSample::kObjects}) {
        const std::vector<v1::RawSample> sx = by_kind(*rx, kind);
        const std::vector<v1::RawSample> sy = by_kind(*ry, kind);
        ASSERT_EQ(sx.size(), sy.size()) << kind;
        for (size_t s = 0; s < sx.size(); ++s) {
          const v1::RawSample& p = sx[s];
          const v1::RawSample& q = sy[s];
          EXPECT_NEAR(p.t(), q.t(), 1e-9);
          if (p.has_laser()) {
            EXPECT_NEAR(p.laser().distance_m(), q.laser().distance_m(), 1e-7);
          } else if (p.has_gripper()) {
            EXPECT_NEAR(p.gripper().finger_position(),
                        q.gripper().finger_position(), 1e-12);
            EXPECT_EQ(p.gripper().force_n(), q.gripper().force_n());
            EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(
                p.gripper().position(), q.gripper().position()));
          } else if (p.has_audio()) {
            EXPECT_EQ(p.audio().pcm16(), q.audio().pcm16());
          } else {
            EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(
                p.objects(), q.objects()));
          }
        }
      }
      // The steps are what wentwrongd fuses from them, labelled from the
      // onset on.
      ASSERT_GE(y.steps.size(), x.steps.size());
      for (const v1::EpisodeStep& step : y.steps) {
        EXPECT_EQ(step.label(), step.observation().t() >= x.info.onset_t()
                                    ? x.info.cause()
                                    : "SAFE");
      }
    }
  }
}

TEST_F(RosbagImportTest, ErrorsNameTheBagTheTopicAndTheMessage) {
  const fs::path out = scratch_ / "out";
  auto import = [&](const fs::path& bag, const std::string& map,
                    const std::string& more = "") {
    return Run(absl::StrCat("import-rosbag --bag ", Q(bag), " --map ", map,
                            " --out ", Q(out), more));
  };
  // Not a bag.
  CommandResult r = import(Write("text.bag", "hello\n"), ExampleMapping());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("text.bag: not a readable bag"));
  // A topic of the mapping that the bag lacks, and one of another type.
  const fs::path one =
      PythonBag("one.bag",
                "w('/wentwrong/episode', String('{\"stamp\":{\"sec\":10},"
                "\"start\":{\"episodeId\":\"e1\"}}'), 10)\n"
                "w('/laser', Int32(3), 10.5)\n"
                "w('/vision', String('{\"stamp\":{\"sec\":11},\"objects\":"
                "{\"detections\": 3}}'), 11)\n"
                "w('/wentwrong/episode', String('{\"stamp\":{\"sec\":12},"
                "\"end\":{}}'), 12)\n");
  r = import(one, ExampleMapping());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("topic /robot/audio/pcm (std_msgs/String) is "
                               "not in the bag; it holds: /laser "
                               "(std_msgs/Int32)"));
  const fs::path laser = Write("laser.json", R"({"inputs": [
      {"topic": "/laser", "type": "sensor_msgs/Range",
       "feeds": "laser.distance_m"}]})");
  r = import(one, Q(laser), " --labels /dev/null");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("topic /laser holds std_msgs/Int32 messages; "
                               "the mapping reads sensor_msgs/Range"));
  // A malformed message: its topic, type and time.
  const fs::path vision = Write("vision.json", R"({"inputs": [
      {"topic": "/vision", "type": "std_msgs/String", "feeds": "objects"}]})");
  r = import(one, Q(vision),
             absl::StrCat(" --labels ", Q(Write("l.csv",
                                                "episode_id,cause,onset_t\n"
                                                "e1,SAFE,\n"))));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("at 11 s: /vision (std_msgs/String): not a "
                               "wentwrong.v1.ObjectDetections"));
  // Labels: a CSV without its header, a cause that is not a class, an
  // episode without a label.
  const fs::path good =
      PythonBag("good.bag",
                "w('/wentwrong/episode', String('{\"stamp\":{\"sec\":10},"
                "\"start\":{\"episodeId\":\"e1\"}}'), 10)\n"
                "w('/vision', String('{\"stamp\":{\"sec\":11},\"objects\":"
                "{\"cameraPosition\": {\"z\": 0.7}}}'), 11)\n"
                "w('/wentwrong/episode', String('{\"stamp\":{\"sec\":12},"
                "\"end\":{}}'), 12)\n");
  r = import(good, Q(vision),
             absl::StrCat(" --labels ", Q(Write("h.csv", "id,cause\n"))));
  EXPECT_THAT(r.err, HasSubstr("h.csv:1: the header must be "
                               "episode_id,cause,onset_t[,scenario]"));
  r = import(good, Q(vision),
             absl::StrCat(" --labels ", Q(Write("c.csv",
                                                "episode_id,cause,"
                                                "onset_t\ne1,OOPS,1\n"))));
  EXPECT_THAT(r.err, HasSubstr("cause \"OOPS\" is not one of the classes"));
  r = import(good, Q(vision),
             absl::StrCat(" --labels ", Q(Write("n.csv",
                                                "episode_id,cause,"
                                                "onset_t\ne2,DIS,1\n"))));
  EXPECT_THAT(r.err, HasSubstr("episode e1 has no label"));
  r = import(good, Q(vision),
             absl::StrCat(" --labels ", Q(Write("ok.csv",
                                                "episode_id,cause,"
                                                "onset_t\ne1,DIS,"
                                                "0.5\n"))));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("imported 1 episodes"));
  // A mapping that does not parse names its file and key.
  r = import(good, Q(Write("bad.json", R"({"inputs": [{"topic": "/v"}]})")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("bad.json: inputs[0].feeds"));
}

}  // namespace
}  // namespace wentwrong
