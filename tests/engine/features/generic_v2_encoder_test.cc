// generic/v2: the layout, every statistic against a direct computation over
// the window, one step at a time equal to EncodeEpisode bit for bit, and
// schemas that do not match refused.
#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "engine/data/csv_import.h"
#include "engine/features/encoder.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/engine/features/feature_test_util.h"

namespace wentwrong {
namespace {

using ::testing::ElementsAre;
using testing::FeatureIndex;
using ::testing::HasSubstr;

// Three episodes of two numeric columns (a noisy ramp with a jump, a
// sine) and a mode column, 40 steps each at irregular times.
Dataset Imported() {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0, 0.3);
  std::string csv = "run,time,a,b,mode,label\n";
  for (int e = 0; e < 3; ++e) {
    double t = 0.5 * e;
    for (int i = 0; i < 40; ++i) {
      t += 0.05 + 0.01 * (i % 3);
      const double a =
          100 + 0.5 * i + (e == 2 && i >= 20 ? 30 : 0) + noise(rng);
      const double b = std::sin(0.3 * i + e);
      csv += absl::StrFormat("r%d,%.3f,%.6f,%.6f,%s,%s\n", e, t, a, b,
                             i % 7 < 4 ? "slow" : "fast",
                             e == 2 && i >= 20 ? "JAM" : "OK");
    }
  }
  std::istringstream in(csv);
  CsvImportOptions options;
  options.episode_column = "run";
  options.time_column = "time";
  options.label_column = "label";
  options.safe_label = "OK";
  options.categorical_columns = {"mode"};
  auto d = ImportCsv(in, options);
  EXPECT_TRUE(d.ok()) << d.status();
  return *std::move(d);
}

FitSchemaOptions Windows(std::vector<int> windows) {
  FitSchemaOptions options;
  options.windows = std::move(windows);
  return options;
}

std::vector<std::string> Names(const v1::FeatureSchema& schema) {
  std::vector<std::string> names;
  for (const auto& f : schema.features()) names.push_back(f.name());
  return names;
}

TEST(GenericV2EncoderTest, IsTheDefaultWithItsLayout) {
  const Dataset d = Imported();
  auto schema = FitSchema(d.info, testing::Pointers(d.episodes), Windows({3}));
  ASSERT_TRUE(schema.ok()) << schema.status();
  EXPECT_EQ(schema->encoder(), "generic/v2");
  EXPECT_THAT(
      Names(*schema),
      ElementsAre("a", "a.diff", "a.mean@3", "a.std@3", "a.min@3", "a.max@3",
                  "a.slope@3", "b", "b.diff", "b.mean@3", "b.std@3", "b.min@3",
                  "b.max@3", "b.slope@3", "elapsed", "mode=fast", "mode=slow"));
  const v1::FeatureSpec& spec = schema->features(4);
  EXPECT_EQ(spec.source(), "a");
  EXPECT_EQ(spec.statistic(), "min");
  EXPECT_EQ(spec.window(), 3u);
  EXPECT_GT(spec.scale(), 0.5);  // fitted: a spans about 20 units
  auto defaults = FitSchema(d.info, testing::Pointers(d.episodes));
  ASSERT_TRUE(defaults.ok());
  EXPECT_EQ(FeatureIndex(*defaults, "b.slope@20"), 2 + 2 * 5 + 2 + 9);
}

// Direct computation of every statistic over the last min(t+1, k) values.
struct Expected {
  double mean, std, min, max, slope;
};
Expected Direct(const std::vector<double>& x, int t, int k) {
  const int n = std::min(t + 1, k);
  std::vector<double> w(x.begin() + (t + 1 - n), x.begin() + t + 1);
  Expected e{};
  for (double v : w) e.mean += v / n;
  double var = 0;
  for (double v : w) var += (v - e.mean) * (v - e.mean) / n;
  e.std = std::sqrt(var);
  e.min = *std::min_element(w.begin(), w.end());
  e.max = *std::max_element(w.begin(), w.end());
  double jm = (n - 1) / 2.0, num = 0, den = 0;
  for (int j = 0; j < n; ++j) {
    num += (j - jm) * (w[j] - e.mean);
    den += (j - jm) * (j - jm);
  }
  e.slope = den > 0 ? num / den : 0;
  return e;
}

TEST(GenericV2EncoderTest, StatisticsMatchADirectComputation) {
  const Dataset d = Imported();
  auto schema =
      FitSchema(d.info, testing::Pointers(d.episodes), Windows({2, 7}));
  ASSERT_TRUE(schema.ok()) << schema.status();
  for (v1::FeatureSpec& spec : *schema->mutable_features()) {
    spec.set_mean(0);
    spec.set_scale(1);
  }
  auto encoder = FeatureEncoder::Create(*schema);
  ASSERT_TRUE(encoder.ok()) << encoder.status();
  for (const Episode& episode : d.episodes) {
    auto x = EncodeEpisode(**encoder, episode);
    ASSERT_TRUE(x.ok()) << x.status();
    for (const std::string column : {"a", "b"}) {
      std::vector<double> raw;
      for (const auto& step : episode.steps) {
        raw.push_back(step.observation().generic().numeric().at(column));
      }
      const int value = FeatureIndex(*schema, column);
      for (int t = 0; t < x->rows(); ++t) {
        const double tol = 1e-4 * (1 + std::abs(raw[t]));
        EXPECT_NEAR((*x)(t, value), raw[t], tol);
        EXPECT_NEAR((*x)(t, value + 1), t == 0 ? 0 : raw[t] - raw[t - 1], tol);
        for (int k : {2, 7}) {
          const Expected e = Direct(raw, t, k);
          const auto at = [&](const char* stat) {
            return (*x)(
                t, FeatureIndex(*schema,
                                absl::StrFormat("%s.%s@%d", column, stat, k)));
          };
          EXPECT_NEAR(at("mean"), e.mean, tol) << column << t << k;
          EXPECT_NEAR(at("std"), e.std, tol) << column << t << k;
          EXPECT_NEAR(at("min"), e.min, tol) << column << t << k;
          EXPECT_NEAR(at("max"), e.max, tol) << column << t << k;
          EXPECT_NEAR(at("slope"), e.slope, tol) << column << t << k;
        }
      }
    }
    const int elapsed = FeatureIndex(*schema, "elapsed");
    const double t0 = episode.steps[0].observation().t();
    for (int t = 0; t < x->rows(); ++t) {
      EXPECT_NEAR((*x)(t, elapsed), episode.steps[t].observation().t() - t0,
                  1e-6);
    }
  }
}

TEST(GenericV2EncoderTest, StepByStepEqualsEncodeEpisodeBitForBit) {
  const Dataset d = Imported();
  auto schema = FitSchema(d.info, testing::Pointers(d.episodes));
  ASSERT_TRUE(schema.ok()) << schema.status();
  auto encoder = FeatureEncoder::Create(*schema);
  ASSERT_TRUE(encoder.ok());
  for (const Episode& episode : d.episodes) {
    auto offline = EncodeEpisode(**encoder, episode);
    ASSERT_TRUE(offline.ok());
    auto state = (*encoder)->NewState();
    std::vector<float> row((*encoder)->size());
    for (size_t t = 0; t < episode.steps.size(); ++t) {
      // A refused observation in between leaves the state as it was.
      v1::Observation bad = episode.steps[t].observation();
      (*bad.mutable_generic()->mutable_numeric())["b"] = NAN;
      ASSERT_FALSE(state->Encode(bad, row.data()).ok());
      ASSERT_TRUE(
          state->Encode(episode.steps[t].observation(), row.data()).ok());
      for (int j = 0; j < (*encoder)->size(); ++j) {
        ASSERT_EQ(row[j], (*offline)(t, j))
            << "step " << t << " feature " << schema->features(j).name();
      }
    }
  }
}

TEST(GenericV2EncoderTest, BadWindowsAndMismatchedSchemasAreRefused) {
  const Dataset d = Imported();
  const auto episodes = testing::Pointers(d.episodes);
  EXPECT_THAT(
      std::string(FitSchema(d.info, episodes, Windows({1})).status().message()),
      HasSubstr("window 1 is outside [2, 1000]"));
  EXPECT_THAT(
      std::string(
          FitSchema(d.info, episodes, Windows({4, 4})).status().message()),
      HasSubstr("window 4 is named twice"));
  EXPECT_THAT(
      std::string(FitSchema(d.info, episodes, Windows({})).status().message()),
      HasSubstr("at least one window"));
  FitSchemaOptions unknown;
  unknown.generic_encoder = "generic/v9";
  EXPECT_THAT(
      std::string(FitSchema(d.info, episodes, unknown).status().message()),
      HasSubstr("generic/v9"));
  auto fitted = FitSchema(d.info, episodes, Windows({3}));
  ASSERT_TRUE(fitted.ok());
  auto refused = [](const v1::FeatureSchema& s, const std::string& part) {
    auto encoder = FeatureEncoder::Create(s);
    ASSERT_FALSE(encoder.ok()) << part;
    EXPECT_THAT(std::string(encoder.status().message()), HasSubstr(part));
  };
  v1::FeatureSchema s = *fitted;
  s.mutable_features(3)->set_window(4);
  refused(s, "expected \"a.std@3\"");
  s = *fitted;
  s.mutable_features(2)->set_window(5000);  // a damaged window: no huge ring
  refused(s, "window 5000 is outside");
  s = *fitted;
  s.mutable_features()->DeleteSubrange(3, 1);
  refused(s, "16 features; its columns and windows make 17");
  s = *fitted;
  s.mutable_features(5)->set_scale(0);
  refused(s, "scale 0");
  s = *fitted;
  s.mutable_features(14)->set_statistic("mean");
  refused(s, "\"elapsed\"");
}

}  // namespace
}  // namespace wentwrong
