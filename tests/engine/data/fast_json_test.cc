// The fast JSON path must agree with protobuf's parser on everything it
// accepts, and the combined ParseJson must accept and refuse exactly what
// protobuf does.
#include "engine/data/fast_json.h"

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "engine/data/json_lines.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/field_comparator.h"
#include "google/protobuf/util/json_util.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "tests/engine/data/test_episodes.h"
#include "wentwrong/v1/dataset.pb.h"

namespace wentwrong::data_internal {
namespace {

using ::google::protobuf::util::MessageDifferencer;

absl::Status ProtobufParse(const std::string& text,
                           google::protobuf::Message* message) {
  google::protobuf::util::JsonParseOptions options;
  const auto status =
      google::protobuf::util::JsonStringToMessage(text, message, options);
  return status.ok() ? absl::OkStatus()
                     : absl::InvalidArgumentError(std::string(
                           status.message().data(), status.message().size()));
}

// Both parsers on `text`: same verdict, and the same message when accepted.
template <typename M>
void ExpectAgree(const std::string& text) {
  M ours, theirs;
  const absl::Status a = ParseJson(text, &ours);
  const absl::Status b = ProtobufParse(text, &theirs);
  ASSERT_EQ(a.ok(), b.ok()) << text << "\n ours: " << a << "\n protobuf: " << b;
  if (a.ok()) {
    google::protobuf::util::DefaultFieldComparator comparator;
    comparator.set_treat_nan_as_equal(true);
    MessageDifferencer differencer;
    differencer.set_field_comparator(&comparator);
    EXPECT_TRUE(differencer.Compare(ours, theirs))
        << text << "\n ours: " << ours.ShortDebugString()
        << "\n protobuf: " << theirs.ShortDebugString();
  }
}

template <typename M>
bool FastAccepts(const std::string& text) {
  M message;
  return FastParseJson(text, &message);
}

std::string Print(const google::protobuf::Message& m, bool snake, bool spaces) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = snake;
  options.add_whitespace = spaces;
  std::string out;
  EXPECT_TRUE(
      google::protobuf::util::MessageToJsonString(m, &out, options).ok());
  return out;
}

double RandomDouble(std::mt19937_64& rng) {
  std::uniform_int_distribution<int> kind(0, 5);
  std::uniform_real_distribution<double> u(-1, 1);
  switch (kind(rng)) {
    case 0:
      return 0.0;
    case 1:
      return -0.0;
    case 2:
      return u(rng) * 1e-310;  // subnormal
    case 3:
      return u(rng) * 1e300;
    case 4:
      return std::round(u(rng) * 1000);
    default:
      return u(rng);
  }
}

std::string RandomText(std::mt19937_64& rng) {
  static const std::vector<std::string> kPieces = {
      "cube", "a\"b", "back\\slash", "tab\there", "line\nbreak", "/",
      "\x7F", "",     "x y",         "\x01"};
  static const std::vector<std::string> kRare = {"Ünïcödé", "\xE2\x82\xAC"};
  std::uniform_int_distribution<size_t> pick(0, kPieces.size() - 1);
  std::uniform_int_distribution<int> rare(0, 19);
  const bool unusual = rare(rng) == 0;
  return kPieces[pick(rng)] + (unusual ? kRare[pick(rng) % 2] : "") +
         kPieces[pick(rng)];
}

v1::EpisodeStep RandomStep(std::mt19937_64& rng) {
  v1::EpisodeStep step;
  std::uniform_int_distribution<int> small(0, 6);
  step.set_label(RandomText(rng));
  v1::Observation* obs = step.mutable_observation();
  obs->set_t(RandomDouble(rng));
  if (small(rng) < 3) {
    auto* g = obs->mutable_generic();
    for (int i = small(rng); i > 0; --i) {
      (*g->mutable_numeric())[RandomText(rng)] = RandomDouble(rng);
      (*g->mutable_categorical())[RandomText(rng)] = RandomText(rng);
    }
    return step;
  }
  auto* m = obs->mutable_manipulation();
  m->set_laser_distance_m(RandomDouble(rng));
  m->set_finger_position(RandomDouble(rng));
  m->set_gripper(static_cast<v1::GripperState>(small(rng) % 3));
  m->set_sound(static_cast<v1::SoundClass>(small(rng) % 4));
  m->mutable_action()->set_type(static_cast<v1::ActionType>(small(rng)));
  m->mutable_action()->set_phase(small(rng));
  m->mutable_action()->set_target(RandomText(rng));
  for (int i = small(rng); i > 0; --i) {
    v1::ObjectBelief* o = m->add_objects();
    o->set_id(RandomText(rng));
    o->set_existence(static_cast<v1::Existence>(small(rng) % 4));
    o->mutable_position()->set_x(RandomDouble(rng));
    o->mutable_position()->set_z(RandomDouble(rng));
    if (small(rng) < 2) o->mutable_offset()->set_y(RandomDouble(rng));
  }
  return step;
}

TEST(FastJsonTest, AgreesWithProtobufOnRandomSteps) {
  std::mt19937_64 rng(7);
  int fast = 0, total = 0;
  for (int i = 0; i < 400; ++i) {
    const v1::EpisodeStep step = RandomStep(rng);
    for (bool snake : {true, false}) {
      for (bool spaces : {false, true}) {
        const std::string text = Print(step, snake, spaces);
        ExpectAgree<v1::EpisodeStep>(text);
        fast += FastAccepts<v1::EpisodeStep>(text);
        ++total;
      }
    }
  }
  // Only texts with bytes outside ASCII leave the fast path.
  EXPECT_GT(fast, total / 3);
}

TEST(FastJsonTest, TakesTheFastPathForWrittenFiles) {
  const Episode e = testing::PickEpisode("p", 20, "LOC", 5);
  for (const v1::EpisodeStep& step : e.steps) {
    auto text = ToJson(step);
    ASSERT_TRUE(text.ok());
    EXPECT_TRUE(FastAccepts<v1::EpisodeStep>(*text)) << *text;
    ExpectAgree<v1::EpisodeStep>(*text);
  }
  auto info = ToJson(e.info);
  ASSERT_TRUE(info.ok());
  EXPECT_TRUE(FastAccepts<v1::EpisodeInfo>(*info)) << *info;
  ExpectAgree<v1::EpisodeInfo>(*info);
  auto dataset = ToJson(testing::GenericInfo());
  ASSERT_TRUE(dataset.ok());
  EXPECT_TRUE(FastAccepts<v1::DatasetInfo>(*dataset)) << *dataset;
}

TEST(FastJsonTest, EdgeCasesAgree) {
  // Each text with the path it must take: the fast parser, or a decline
  // to protobuf's (whose answer ParseJson then returns). A fast path that
  // declined everything would still agree; this pins down that it does not.
  enum Path { kFast, kDeclined };
  const std::vector<std::pair<std::string, Path>> texts = {
      {R"({})", kFast},
      {R"(  {"label" : "SAFE" }  )", kFast},
      {R"({"label":"SAFE"} x)", kDeclined},
      {R"({"label":"SAFE",})", kDeclined},
      {R"({"label":null})", kDeclined},
      {R"({"label":"a","label":"b"})", kDeclined},
      {R"({"label":"a\u00e9\u20ac\/\b\f\n\r\t\"\\"})", kFast},
      {R"({"label":"\ud83d\ude00"})", kDeclined},
      {R"({"label":"\ud83d"})", kDeclined},
      {R"({"label":"\u0000"})", kDeclined},
      {R"({"label":"\x"})", kDeclined},
      {R"({"label":3})", kDeclined},
      {R"({"observation":{"t":"NaN"}})", kDeclined},
      {R"({"observation":{"t":"1.5"}})", kDeclined},
      {R"({"observation":{"t":-0}})", kFast},
      {R"({"observation":{"t":1E+2}})", kFast},
      {R"({"observation":{"t":01}})", kDeclined},
      {R"({"observation":{"t":1.}})", kDeclined},
      {R"({"observation":{"t":.5}})", kDeclined},
      {R"({"observation":{"t":1e400}})", kDeclined},
      {R"({"observation":{"t":4.9e-324}})", kFast},
      {R"({"observation":{"t":true}})", kDeclined},
      {R"({"observation":{"manipulation":{},"generic":{}}})", kDeclined},
      {R"({"observation":{"generic":{"numeric":{"a":1,"a":2}}}})", kDeclined},
      {R"({"observation":{"generic":{"numeric":{"a":null}}}})", kDeclined},
      {R"({"observation":{"generic":{"numeric":{"a":"Infinity"}}}})",
       kDeclined},
      {R"({"observation":{"manipulation":{"sound":2}}})", kDeclined},
      {R"({"observation":{"manipulation":{"sound":"SOUND_CLASS_LOUD"}}})",
       kDeclined},
      {R"({"observation":{"manipulation":{"objects":[]}}})", kFast},
      {R"({"observation":{"manipulation":{"objects":[{},{"id":"b"}]}}})",
       kFast},
      {R"({"observation":{"manipulation":{"objects":{}}}})", kDeclined},
      {R"({"observation":{"manipulation":{"action":{"phase":-1}}}})",
       kDeclined},
      {R"({"observation":{"manipulation":{"action":{"phase":4294967296}}}})",
       kDeclined},
      {R"({"observation":{"manipulation":{"action":{"phase":2.0}}}})",
       kDeclined},
      {R"({"observation":{"manipulation":{"laserDistanceM":0.5}}})", kFast},
      {R"({"observation":{"manipulation":{"laser_distanceM":0.5}}})",
       kDeclined},
      {R"({"observation":{"manipulation":{"bogus":1}}})", kDeclined},
      {R"({"bogus":{"deep":[1,2,{"x":null}]}})", kDeclined},
      {"{\"label\":\"tab\there\"}", kDeclined},
      {"{\"label\":\"caf\xC3\xA9\"}", kDeclined},
  };
  for (const auto& [text, path] : texts) {
    ExpectAgree<v1::EpisodeStep>(text);
    EXPECT_EQ(FastAccepts<v1::EpisodeStep>(text), path == kFast) << text;
  }
  ExpectAgree<v1::EpisodeInfo>(R"({"id":"a","onset_t":0,"onsetStep":0})");
  ExpectAgree<v1::EpisodeInfo>(R"({"id":"a","onset_step":2147483648})");
  ExpectAgree<v1::EpisodeInfo>(R"({"id":"a","onset_step":-2147483648})");
  ExpectAgree<v1::EpisodeInfo>(R"({"steps":-1})");
  ExpectAgree<v1::DatasetInfo>(R"({"classes":["A","B"],"categorical":)"
                               R"([{"name":"m","values":["x"]}]})");
  ExpectAgree<v1::DatasetInfo>(R"({"classes":["A",null]})");
}

// Found by fuzz/jsonl_step_fuzz: the fast path read every negative zero as
// +0, but protobuf keeps the sign of -0.0, -0e0, -0.0E32 (only the integer
// -0 becomes +0). MessageDifferencer calls -0 and +0 equal, so the sign is
// compared here.
TEST(FastJsonTest, NegativeZeroHasProtobufsSign) {
  for (const std::string number : {"-0", "-0.0", "-0e0", "-0.0E32", "-0E5"}) {
    const std::string text = R"({"observation":{"t":)" + number +
                             R"(,"manipulation":{"finger_position":)" + number +
                             "}}}";
    EXPECT_TRUE(FastAccepts<v1::EpisodeStep>(text)) << text;
    v1::EpisodeStep ours, theirs;
    ASSERT_TRUE(ParseJson(text, &ours).ok()) << text;
    ASSERT_TRUE(ProtobufParse(text, &theirs).ok()) << text;
    EXPECT_EQ(std::signbit(ours.observation().t()),
              std::signbit(theirs.observation().t()))
        << text;
    EXPECT_EQ(
        std::signbit(ours.observation().manipulation().finger_position()),
        std::signbit(theirs.observation().manipulation().finger_position()))
        << text;
  }
}

}  // namespace
}  // namespace wentwrong::data_internal
