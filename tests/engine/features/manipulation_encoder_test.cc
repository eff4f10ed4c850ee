#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "engine/data/dataset.h"
#include "engine/features/encoder.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/engine/data/test_episodes.h"
#include "tests/engine/features/feature_test_util.h"

namespace wentwrong {
namespace {

using testing::AddObject;
using testing::FeatureIndex;
using ::testing::HasSubstr;
using testing::PickEpisode;

std::vector<Episode> Training() {
  return {PickEpisode("a", 40), PickEpisode("b", 30, "LOC", 12),
          PickEpisode("c", 25, "DIS", 5)};
}

v1::FeatureSchema Fitted() {
  const std::vector<Episode> train = Training();
  auto schema =
      FitSchema(testing::ManipulationInfo(), testing::Pointers(train));
  EXPECT_TRUE(schema.ok()) << schema.status();
  return *schema;
}

TEST(ManipulationEncoderTest, LayoutHasUniqueNamesAndOneHotGroups) {
  const v1::FeatureSchema schema = Fitted();
  EXPECT_EQ(schema.encoder(), "manipulation/v1");
  auto encoder = FeatureEncoder::Create(schema);
  ASSERT_TRUE(encoder.ok()) << encoder.status();
  EXPECT_EQ((*encoder)->size(), schema.features_size());
  EXPECT_EQ((*encoder)->size(), 45);
  std::set<std::string> names;
  std::map<std::string, int> group_sizes;
  for (const v1::FeatureSpec& spec : schema.features()) {
    EXPECT_TRUE(names.insert(spec.name()).second) << spec.name();
    EXPECT_EQ(spec.kind() == v1::FeatureSpec::KIND_INDICATOR,
              !spec.group().empty())
        << spec.name();
    if (!spec.group().empty()) ++group_sizes[spec.group()];
  }
  EXPECT_EQ(group_sizes["action"], 7);
  EXPECT_EQ(group_sizes["phase"], 7);
  EXPECT_EQ(group_sizes["sound"], 3);
  EXPECT_EQ(group_sizes["target.existence"], 4);
  for (const Episode& e : Training()) {
    auto x = EncodeEpisode(**encoder, e);
    ASSERT_TRUE(x.ok()) << x.status();
    ASSERT_EQ(x->rows(), static_cast<int>(e.steps.size()));
    for (int t = 0; t < x->rows(); ++t) {
      std::map<std::string, float> sums;
      for (int j = 0; j < x->cols(); ++j) {
        const v1::FeatureSpec& spec = schema.features(j);
        if (spec.group().empty()) continue;
        const float v = (*x)(t, j);
        EXPECT_TRUE(v == 0.0f || v == 1.0f) << spec.name();
        sums[spec.group()] += v;
      }
      for (const auto& [group, sum] : sums) {
        EXPECT_EQ(sum, 1.0f) << group << " at step " << t;
      }
    }
  }
}

TEST(ManipulationEncoderTest, ScalingIsFittedOnTheTrainingSteps) {
  const v1::FeatureSchema schema = Fitted();
  auto encoder = FeatureEncoder::Create(schema);
  ASSERT_TRUE(encoder.ok()) << encoder.status();
  const int n = (*encoder)->size();
  std::vector<double> sum(n, 0), sum2(n, 0);
  double count = 0;
  for (const Episode& e : Training()) {
    auto x = EncodeEpisode(**encoder, e);
    ASSERT_TRUE(x.ok()) << x.status();
    for (int t = 0; t < x->rows(); ++t, ++count) {
      for (int j = 0; j < n; ++j) {
        sum[j] += (*x)(t, j);
        sum2[j] += (*x)(t, j) * (*x)(t, j);
      }
    }
  }
  int varying = 0;
  for (int j = 0; j < n; ++j) {
    const v1::FeatureSpec& spec = schema.features(j);
    if (spec.kind() != v1::FeatureSpec::KIND_CONTINUOUS) continue;
    const double mean = sum[j] / count;
    const double var = sum2[j] / count - mean * mean;
    EXPECT_NEAR(mean, 0.0, 1e-4) << spec.name();
    if (var > 1e-6) {
      ++varying;
      EXPECT_NEAR(var, 1.0, 1e-3) << spec.name();
    } else {  // constant on the training data: unscaled, encodes as 0
      EXPECT_EQ(spec.scale(), 1.0) << spec.name();
    }
  }
  EXPECT_GE(varying, 5);
  const int laser = FeatureIndex(schema, "laser_distance");
  ASSERT_GE(laser, 0);
  EXPECT_GT(schema.features(laser).scale(), 0.01);
}

// One step of a pick of "cube" with "milk" beside it.
v1::Observation Step(double t, v1::Existence cube, double x, double z,
                     bool milk) {
  v1::Observation obs;
  obs.set_t(t);
  v1::ManipulationObservation* m = obs.mutable_manipulation();
  m->mutable_action()->set_type(v1::ACTION_TYPE_PICK_UP);
  m->mutable_action()->set_phase(2);
  m->mutable_action()->set_target("cube");
  AddObject(m, "cube", cube, x, 0, z);
  if (milk) AddObject(m, "milk", v1::EXISTENCE_YES, 0.1, 0.2, 0.1);
  return obs;
}

TEST(ManipulationEncoderTest, DisplacementSinceLastSeenAndSinceStart) {
  const Episode any = PickEpisode("any", 3);
  auto encoder = testing::RawEncoder(testing::ManipulationInfo(), any);
  const v1::FeatureSchema& schema = encoder->schema();
  const int seen = FeatureIndex(schema, "target.displacement_since_seen");
  const int start = FeatureIndex(schema, "target.displacement_since_start");
  const int height = FeatureIndex(schema, "target.height_change");
  const int unknown = FeatureIndex(schema, "target.existence=unknown");
  const int missing = FeatureIndex(schema, "others.missing=yes");
  const int others_no = FeatureIndex(schema, "others.count_no");
  const std::vector<v1::Observation> steps = {
      Step(0.0, v1::EXISTENCE_YES, 0.4, 0.0, true),
      Step(0.1, v1::EXISTENCE_UNKNOWN, 0.4, 0.0, true),
      Step(0.2, v1::EXISTENCE_UNKNOWN, 0.5, 0.0, true),
      Step(0.3, v1::EXISTENCE_YES, 0.7, 0.0, false),
      Step(0.4, v1::EXISTENCE_YES, 0.7, 0.1, true),
      Step(0.5, v1::EXISTENCE_NO, 0.0, 0.0, true),  // gone: position void
      Step(0.6, v1::EXISTENCE_YES, 0.7, 0.0, true)};
  const double expected_seen[] = {0, 0, 0.1, 0.3, 0.1, 0, 0.1};
  const double expected_start[] = {0, 0, 0.1, 0.3, std::sqrt(0.1), 0, 0.3};
  const double expected_height[] = {0, 0, 0, 0, 0.1, 0, 0};
  const float expected_unknown[] = {0, 1, 1, 0, 0, 0, 0};
  const float expected_missing[] = {0, 0, 0, 1, 0, 0, 0};
  auto state = encoder->NewState();
  std::vector<float> x(encoder->size());
  for (size_t t = 0; t < steps.size(); ++t) {
    ASSERT_TRUE(state->Encode(steps[t], x.data()).ok());
    EXPECT_NEAR(x[seen], expected_seen[t], 1e-6) << "step " << t;
    EXPECT_NEAR(x[start], expected_start[t], 1e-6) << "step " << t;
    EXPECT_NEAR(x[height], expected_height[t], 1e-6) << "step " << t;
    EXPECT_EQ(x[unknown], expected_unknown[t]) << "step " << t;
    EXPECT_EQ(x[missing], expected_missing[t]) << "step " << t;
    EXPECT_EQ(x[others_no], expected_missing[t]) << "step " << t;
  }
}

TEST(ManipulationEncoderTest, RolesActionPhaseSoundAndOffset) {
  auto encoder =
      testing::RawEncoder(testing::ManipulationInfo(), PickEpisode("any", 3));
  const v1::FeatureSchema& schema = encoder->schema();
  v1::Observation obs;
  obs.set_t(1);
  v1::ManipulationObservation* m = obs.mutable_manipulation();
  m->set_sound(v1::SOUND_CLASS_DROP);
  m->set_laser_distance_m(0.25);
  m->mutable_action()->set_type(v1::ACTION_TYPE_PUT_DOWN_ON);
  m->mutable_action()->set_phase(6);
  m->mutable_action()->set_target("c");
  m->mutable_action()->set_support("b");
  AddObject(m, "b", v1::EXISTENCE_NO, 0, 0, 0.05);
  v1::ObjectBelief* c = AddObject(m, "c", v1::EXISTENCE_YES, 0.03, 0, 0.1);
  c->set_on("b");
  c->mutable_offset()->set_x(0.03);
  c->mutable_offset()->set_y(0.04);
  std::vector<float> x(encoder->size());
  ASSERT_TRUE(encoder->NewState()->Encode(obs, x.data()).ok());
  auto at = [&](const char* name) {
    const int i = FeatureIndex(schema, name);
    EXPECT_GE(i, 0) << name;
    return i < 0 ? -1.0f : x[i];
  };
  EXPECT_EQ(at("sound=drop"), 1);
  EXPECT_EQ(at("sound=none"), 0);
  EXPECT_EQ(at("action=put_down_on"), 1);
  EXPECT_EQ(at("phase=6"), 1);
  EXPECT_EQ(at("gripper=unknown"), 1);
  EXPECT_EQ(at("target.existence=yes"), 1);
  EXPECT_EQ(at("support.existence=no"), 1);
  EXPECT_NEAR(at("target.offset"), 0.05, 1e-6);
  EXPECT_NEAR(at("laser_distance"), 0.25, 1e-6);
  EXPECT_EQ(at("others.count_yes"), 0);
  EXPECT_EQ(at("others.missing=no"), 1);
  // Without an action there is no target or support.
  m->clear_action();
  obs.set_t(2);
  ASSERT_TRUE(encoder->NewState()->Encode(obs, x.data()).ok());
  EXPECT_EQ(at("action=none"), 1);
  EXPECT_EQ(at("phase=none"), 1);
  EXPECT_EQ(at("target.existence=none"), 1);
  EXPECT_EQ(at("support.existence=none"), 1);
  EXPECT_EQ(at("others.count_yes"), 1);
  EXPECT_EQ(at("others.count_no"), 1);
}

TEST(ManipulationEncoderTest, SchemaMismatchIsRefused) {
  const v1::FeatureSchema good = Fitted();
  auto expect_refused = [](const v1::FeatureSchema& schema,
                           const std::string& part) {
    auto encoder = FeatureEncoder::Create(schema);
    ASSERT_FALSE(encoder.ok());
    EXPECT_EQ(encoder.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(encoder.status().message()), HasSubstr(part));
  };
  v1::FeatureSchema s = good;
  s.mutable_features(4)->set_name("gripper=shut");
  expect_refused(s, "schema feature 4 is \"gripper=shut\"");
  s = good;
  s.mutable_features()->RemoveLast();
  expect_refused(s, "schema has 44 features but manipulation/v1 produces 45");
  s = good;
  s.mutable_features(0)->set_kind(v1::FeatureSpec::KIND_INDICATOR);
  expect_refused(s, "another encoder version");
  s = good;
  s.set_encoder("manipulation/v0");
  expect_refused(s, "unknown feature encoder \"manipulation/v0\"");
  s = good;
  s.mutable_features(1)->set_scale(0);
  expect_refused(s, "scale 0");
  s = good;
  s.mutable_features(2)->set_mean(std::nan(""));
  expect_refused(s, "must be finite");
}

TEST(ManipulationEncoderTest, BadObservationLeavesTheStateUnchanged) {
  auto encoder = FeatureEncoder::Create(Fitted());
  ASSERT_TRUE(encoder.ok());
  const Episode e = PickEpisode("e", 6, "LOC", 2);
  std::vector<float> a((*encoder)->size()), b((*encoder)->size());
  auto clean = (*encoder)->NewState();
  auto dirty = (*encoder)->NewState();
  for (int t = 0; t < 6; ++t) {
    const v1::Observation& obs = e.steps[t].observation();
    if (t == 3) {
      v1::Observation bad = obs;
      bad.mutable_manipulation()->set_gripper_force(std::nan(""));
      bad.mutable_manipulation()->mutable_objects(0)->mutable_position()->set_x(
          9);
      const absl::Status status = dirty->Encode(bad, b.data());
      EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
      EXPECT_THAT(std::string(status.message()), HasSubstr("gripper_force"));
      v1::Observation generic;
      generic.set_t(obs.t());
      generic.mutable_generic();
      EXPECT_THAT(std::string(dirty->Encode(generic, b.data()).message()),
                  HasSubstr("observation.manipulation is missing"));
      v1::Observation phase = obs;
      phase.mutable_manipulation()->mutable_action()->set_phase(7);
      EXPECT_THAT(std::string(dirty->Encode(phase, b.data()).message()),
                  HasSubstr("action.phase is 7"));
      v1::Observation early = obs;
      early.set_t(0.05);
      EXPECT_THAT(std::string(dirty->Encode(early, b.data()).message()),
                  HasSubstr("must be finite and after"));
    }
    ASSERT_TRUE(clean->Encode(obs, a.data()).ok());
    ASSERT_TRUE(dirty->Encode(obs, b.data()).ok());
    EXPECT_EQ(a, b) << "step " << t;
  }
}

TEST(ManipulationEncoderTest, FitAndEncodeErrors) {
  EXPECT_EQ(FitSchema(testing::ManipulationInfo(), {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  Episode e = PickEpisode("broken", 5);
  e.steps[3].mutable_observation()->mutable_manipulation()->set_finger_position(
      INFINITY);
  const auto fit = FitSchema(testing::ManipulationInfo(), {&e});
  ASSERT_FALSE(fit.ok());
  EXPECT_THAT(std::string(fit.status().message()),
              HasSubstr("episode \"broken\" step 3: "
                        "observation.manipulation.finger_position is inf"));
  const Episode ok = PickEpisode("ok", 5);
  FitSchemaOptions options;
  options.min_scale = 0;
  EXPECT_FALSE(FitSchema(testing::ManipulationInfo(), {&ok}, options).ok());
}

// The shipped sample, once it exists, encodes without error.
TEST(ManipulationEncoderTest, SampleDataSetEncodes) {
  const char* root = std::getenv("WENTWRONG_SOURCE_DIR");
  const std::filesystem::path dir =
      std::filesystem::path(root ? root : ".") / "data" / "sample";
  if (!std::filesystem::exists(dir / "manifest.jsonl")) {
    GTEST_SKIP() << "no sample data set at " << dir;
  }
  auto dataset = ReadDataset(dir);
  ASSERT_TRUE(dataset.ok()) << dataset.status();
  std::vector<const Episode*> all;
  for (const Episode& e : dataset->episodes) all.push_back(&e);
  auto schema = FitSchema(dataset->info, all);
  ASSERT_TRUE(schema.ok()) << schema.status();
  auto encoder = FeatureEncoder::Create(*schema);
  ASSERT_TRUE(encoder.ok()) << encoder.status();
  for (const Episode* e : all) {
    auto x = EncodeEpisode(**encoder, *e);
    ASSERT_TRUE(x.ok()) << x.status();
    EXPECT_TRUE(x->allFinite()) << e->info.id();
  }
}

}  // namespace
}  // namespace wentwrong
