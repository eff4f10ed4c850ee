// AdaptArowBundle: a trained crf-arow bundle corrected online on one
// sequence labels that sequence as corrected afterwards.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>

#include "engine/identify/crf/crf_arow_trainer.h"
#include "engine/identify/crf/crf_engine.h"
#include "engine/identify/crf/crf_kinds.h"

namespace wentwrong::crf {
namespace {

// Two classes; feature 0 says which (plus noise).
TrainingSet TwoClasses(int sequences, int T, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.0f, 0.3f);
  TrainingSet set;
  set.classes = {"SAFE", "SLIP"};
  set.num_features = 1;
  for (int s = 0; s < sequences; ++s) {
    LabelledSequence seq;
    seq.x.resize(T, 1);
    for (int t = 0; t < T; ++t) {
      const int y = t >= T / 2 && s % 2 == 1 ? 1 : 0;
      seq.y.push_back(y);
      seq.x(t, 0) = (y == 1 ? 2.0f : 0.0f) + noise(rng);
    }
    set.sequences.push_back(std::move(seq));
  }
  return set;
}

TEST(CrfAdaptTest, ACorrectionRelabelsTheSequence) {
  const TrainingSet set = TwoClasses(20, 40, 1);
  TrainOptions options;
  options.params = {{"epochs", "10"}};
  auto trained = ArowKind().train(set, options);
  ASSERT_TRUE(trained.ok()) << trained.status();
  // A safe-looking sequence an operator says was SLIP from step 10 on.
  LabelledSequence corrected = set.sequences[0];
  for (int t = 10; t < 40; ++t) corrected.y[t] = 1;
  auto before = LoadCrfEngine(trained->bundle);
  ASSERT_TRUE(before.ok());
  auto labelled = (*before)->Label(corrected.x);
  ASSERT_TRUE(labelled.ok());
  EXPECT_EQ(labelled->labels[30], 0);

  int passes = 0;
  int64_t remaining = -1;
  auto adapted = AdaptArowBundle(trained->bundle, corrected, ArowOptions(), 50,
                                 &passes, &remaining);
  ASSERT_TRUE(adapted.ok()) << adapted.status();
  EXPECT_EQ(remaining, 0);
  EXPECT_GE(passes, 2);
  EXPECT_EQ(adapted->engine(), "crf-arow");
  EXPECT_EQ(adapted->classes_size(), 2);
  auto after = LoadCrfEngine(*adapted);
  ASSERT_TRUE(after.ok()) << after.status();
  auto relabelled = (*after)->Label(corrected.x);
  ASSERT_TRUE(relabelled.ok());
  EXPECT_EQ(relabelled->labels, corrected.y);
  // The original bundle is untouched.
  auto again = LoadCrfEngine(trained->bundle);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ((*again)->Label(corrected.x)->labels, labelled->labels);
}

TEST(CrfAdaptTest, RefusesWhatDoesNotFit) {
  const TrainingSet set = TwoClasses(4, 10, 2);
  auto trained = ArowKind().train(set, TrainOptions());
  ASSERT_TRUE(trained.ok());
  LabelledSequence wide = set.sequences[0];
  wide.x.resize(10, 3);
  int passes = 0;
  int64_t remaining = 0;
  EXPECT_FALSE(AdaptArowBundle(trained->bundle, wide, ArowOptions(), 5, &passes,
                               &remaining)
                   .ok());
  LabelledSequence bad_label = set.sequences[0];
  bad_label.y[0] = 7;
  EXPECT_FALSE(AdaptArowBundle(trained->bundle, bad_label, ArowOptions(), 5,
                               &passes, &remaining)
                   .ok());
  EXPECT_FALSE(AdaptArowBundle(trained->bundle, set.sequences[0], ArowOptions(),
                               0, &passes, &remaining)
                   .ok());
}

}  // namespace
}  // namespace wentwrong::crf
