#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "engine/data/csv_import.h"
#include "engine/features/encoder.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/engine/data/test_episodes.h"
#include "tests/engine/features/feature_test_util.h"

namespace wentwrong {
namespace {

using ::testing::ElementsAre;
using testing::FeatureIndex;
using ::testing::HasSubstr;

Dataset Imported() {
  std::istringstream csv(
      "run,time,current,mode,label,flat\n"
      "r1,0,1.0,slow,OK,5\n"
      "r1,1,2.0,fast,OK,5\n"
      "r1,2,3.0,fast,JAM,5\n"
      "r2,0,4.0,slow,OK,5\n"
      "r2,1,5.0,idle,OK,5\n");
  CsvImportOptions options;
  options.episode_column = "run";
  options.time_column = "time";
  options.label_column = "label";
  options.safe_label = "OK";
  options.categorical_columns = {"mode"};
  auto d = ImportCsv(csv, options);
  EXPECT_TRUE(d.ok()) << d.status();
  return *std::move(d);
}

// generic/v1, which models trained before generic/v2 carry.
FitSchemaOptions V1() {
  FitSchemaOptions options;
  options.generic_encoder = "generic/v1";
  return options;
}

std::vector<std::string> Names(const v1::FeatureSchema& schema) {
  std::vector<std::string> names;
  for (const auto& f : schema.features()) names.push_back(f.name());
  return names;
}

TEST(GenericEncoderTest, EncodesAnImportedCsv) {
  const Dataset d = Imported();
  auto schema = FitSchema(d.info, testing::Pointers(d.episodes), V1());
  ASSERT_TRUE(schema.ok()) << schema.status();
  EXPECT_EQ(schema->encoder(), "generic/v1");
  EXPECT_THAT(Names(*schema), ElementsAre("current", "flat", "mode=fast",
                                          "mode=idle", "mode=slow"));
  const v1::FeatureSpec& current = schema->features(0);
  EXPECT_EQ(current.source(), "current");
  EXPECT_DOUBLE_EQ(current.mean(), 3.0);
  EXPECT_NEAR(current.scale(), std::sqrt(2.0), 1e-9);
  EXPECT_EQ(schema->features(1).scale(), 1.0);  // constant column: unscaled
  EXPECT_EQ(schema->features(3).group(), "mode");
  EXPECT_EQ(schema->features(3).category(), "idle");
  auto encoder = FeatureEncoder::Create(*schema);
  ASSERT_TRUE(encoder.ok()) << encoder.status();
  auto x = EncodeEpisode(**encoder, d.episodes[1]);
  ASSERT_TRUE(x.ok()) << x.status();
  ASSERT_EQ(x->rows(), 2);
  EXPECT_NEAR((*x)(0, 0), 1.0 / std::sqrt(2.0), 1e-6);
  EXPECT_EQ((*x)(0, 1), 0.0f);
  EXPECT_THAT(std::vector<float>(x->row(1).begin() + 2, x->row(1).end()),
              ElementsAre(0, 1, 0));
  EXPECT_THAT(std::vector<float>(x->row(0).begin() + 2, x->row(0).end()),
              ElementsAre(0, 0, 1));
}

TEST(GenericEncoderTest, MissingOrUnknownValuesAreNamed) {
  const Dataset d = Imported();
  auto schema = FitSchema(d.info, testing::Pointers(d.episodes), V1());
  ASSERT_TRUE(schema.ok());
  auto encoder = FeatureEncoder::Create(*schema);
  ASSERT_TRUE(encoder.ok());
  std::vector<float> x((*encoder)->size());
  v1::Observation obs = d.episodes[0].steps[0].observation();
  obs.mutable_generic()->mutable_numeric()->erase("flat");
  EXPECT_THAT(
      std::string((*encoder)->NewState()->Encode(obs, x.data()).message()),
      HasSubstr("numeric has no value \"flat\""));
  obs = d.episodes[0].steps[0].observation();
  (*obs.mutable_generic()->mutable_categorical())["mode"] = "turbo";
  EXPECT_THAT(
      std::string((*encoder)->NewState()->Encode(obs, x.data()).message()),
      HasSubstr("\"turbo\", not a category the model knows (fast, "
                "idle, slow)"));
  obs = d.episodes[0].steps[0].observation();
  (*obs.mutable_generic()->mutable_numeric())["current"] = NAN;
  EXPECT_THAT(
      std::string((*encoder)->NewState()->Encode(obs, x.data()).message()),
      HasSubstr("numeric[\"current\"] is nan"));
  obs = d.episodes[0].steps[0].observation();
  (*obs.mutable_generic()->mutable_numeric())["extra"] = 1;  // ignored
  EXPECT_TRUE((*encoder)->NewState()->Encode(obs, x.data()).ok());
  obs.clear_generic();
  obs.mutable_manipulation();
  EXPECT_THAT(
      std::string((*encoder)->NewState()->Encode(obs, x.data()).message()),
      HasSubstr("observation.generic is missing"));
}

TEST(GenericEncoderTest, SchemaMismatchIsRefused) {
  const Dataset d = Imported();
  auto fitted = FitSchema(d.info, testing::Pointers(d.episodes), V1());
  ASSERT_TRUE(fitted.ok());
  auto refused = [](const v1::FeatureSchema& s, const std::string& part) {
    auto encoder = FeatureEncoder::Create(s);
    ASSERT_FALSE(encoder.ok());
    EXPECT_THAT(std::string(encoder.status().message()), HasSubstr(part));
  };
  v1::FeatureSchema s = *fitted;
  s.mutable_features(2)->set_name("mode=quick");
  refused(s, "indicator not named source=category");
  s = *fitted;
  s.mutable_features(0)->set_source("");
  refused(s, "no source column");
  s = *fitted;
  *s.mutable_features(1) = s.features(0);
  refused(s, "the name repeats");
  s = *fitted;
  s.mutable_features(0)->set_kind(v1::FeatureSpec::KIND_UNSPECIFIED);
  refused(s, "kind is unspecified");
  s = *fitted;
  s.clear_features();
  refused(s, "no features");
}

TEST(GenericEncoderTest, MinScaleOption) {
  const Dataset d = Imported();
  FitSchemaOptions options = V1();
  options.min_scale = 2.0;  // above the std of "current", sqrt(2)
  auto schema = FitSchema(d.info, testing::Pointers(d.episodes), options);
  ASSERT_TRUE(schema.ok());
  EXPECT_EQ(schema->features(0).scale(), 1.0);
  EXPECT_EQ(schema->features(1).scale(), 1.0);
  options.min_scale = 1.0;
  schema = FitSchema(d.info, testing::Pointers(d.episodes), options);
  ASSERT_TRUE(schema.ok());
  EXPECT_NEAR(schema->features(0).scale(), std::sqrt(2.0), 1e-9);
}

}  // namespace
}  // namespace wentwrong
