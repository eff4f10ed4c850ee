#include "engine/eval/protocol.h"

#include "engine/eval/report.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/engine/train/toy_dataset.h"

namespace wentwrong::eval {
namespace {

using ::testing::HasSubstr;

EvalOptions Options(int threads) {
  EvalOptions o;
  o.split.splits = 3;
  o.split.train_fraction = 0.67;
  o.split.seed = 11;
  o.engines = {"hmm", "crf-lbfgs"};
  o.params["crf-lbfgs"] = {{"max_iterations", "40"}};
  o.threads = threads;
  o.inner_folds = 0;  // the consensus is then the plain majority
  o.baseline.enabled = false;
  return o;
}

TEST(RunEvaluationTest, PlantedSignalIsFoundAndEverythingIsCounted) {
  const Dataset d = testing::ToyDataset();
  std::vector<int> done;
  EvalOptions o = Options(2);
  o.progress = [&](const EvalProgress& p) {
    done.push_back(p.done);
    EXPECT_EQ(p.total, 6);
  };
  absl::StatusOr<EvalReport> r = RunEvaluation(d, o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(done, (std::vector<int>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(r->data, "toy");
  EXPECT_EQ(r->splits, 3);
  EXPECT_EQ(r->episodes, 18);
  // Stratified: round(0.67 * 6) = 4 of 6 per class train, 2 test.
  EXPECT_EQ(r->test_episodes, 6);
  ASSERT_EQ(r->test_ids.size(), 3u);
  EXPECT_EQ(r->test_ids[0].size(), 6u);
  EXPECT_NE(r->test_ids[0], r->test_ids[1]);
  // The two engines and their consensus, with the same figures.
  ASSERT_EQ(r->engines.size(), 3u);
  EXPECT_EQ(r->engines[2].engine, "consensus");
  EXPECT_EQ(r->consensus_rule, "weighted");
  EXPECT_EQ(r->consensus_weights[0], (std::vector<double>{1, 1, 1}));
  for (const EngineSummary& e : r->engines) {
    EXPECT_EQ(e.splits.size(), 3u);
    EXPECT_EQ(e.steps.Total(), 3 * 6 * 24) << e.engine;
    EXPECT_EQ(e.cases.Total(), 3 * 4) << e.engine;  // anomalous only
    EXPECT_EQ(e.cases.RowTotal(kSafeClass), 0);
    EXPECT_EQ(e.cases_all.Total(), 3 * 6);
    EXPECT_GT(e.overall.f1.mean, 0.7) << e.engine;
    EXPECT_GE(e.case_accuracy.mean, 0.75) << e.engine;
    EXPECT_EQ(e.case_accuracy.n, 3);
  }
}

TEST(RunEvaluationTest, ResultsDoNotDependOnTheThreadBudget) {
  const Dataset d = testing::ToyDataset();
  absl::StatusOr<EvalReport> one = RunEvaluation(d, Options(1));
  absl::StatusOr<EvalReport> two = RunEvaluation(d, Options(3));
  ASSERT_TRUE(one.ok() && two.ok());
  for (size_t e = 0; e < one->engines.size(); ++e) {
    EXPECT_EQ(one->engines[e].steps.Rows(), two->engines[e].steps.Rows());
    EXPECT_EQ(one->engines[e].cases_all.Rows(),
              two->engines[e].cases_all.Rows());
    EXPECT_EQ(one->engines[e].overall.f1.mean, two->engines[e].overall.f1.mean);
    EXPECT_EQ(one->engines[e].overall.f1.std, two->engines[e].overall.f1.std);
  }
}

TEST(RunEvaluationTest, ErrorsNameTheSplitAndEngine) {
  const Dataset d = testing::ToyDataset();
  EvalOptions o = Options(2);
  o.params["hmm"] = {{"no_such_key", "1"}};
  absl::StatusOr<EvalReport> r = RunEvaluation(d, o);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("split 1, hmm: "));
  EXPECT_THAT(r.status().message(), HasSubstr("no_such_key"));
  o = Options(0);
  EXPECT_EQ(RunEvaluation(d, o).status().code(),
            absl::StatusCode::kInvalidArgument);
  o = Options(1);
  o.engines.clear();
  EXPECT_EQ(RunEvaluation(d, o).status().code(),
            absl::StatusCode::kInvalidArgument);
  o.engines = {"hmm", "hmm"};
  EXPECT_THAT(RunEvaluation(d, o).status().message(), HasSubstr("named twice"));
  o.engines = {"nope"};
  EXPECT_EQ(RunEvaluation(d, o).status().code(), absl::StatusCode::kNotFound);
}

// With inner folds every engine gets a weight from its verdicts on held-out
// training episodes; the consensus is scored like an engine; --tune reports
// what it chose for every split; the baselines are scored on the same
// splits.
TEST(RunEvaluationTest, InnerFoldsWeightTheConsensusAndTuneChooses) {
  const Dataset d = testing::ToyDataset();
  EvalOptions o = Options(2);
  o.engines = {"hmm", "forest"};
  o.params.clear();
  o.inner_folds = 2;
  o.tune = true;
  o.baseline.enabled = true;
  absl::StatusOr<EvalReport> r = RunEvaluation(d, o);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->engines.size(), 3u);
  ASSERT_EQ(r->consensus_weights.size(), 2u);
  for (const std::vector<double>& w : r->consensus_weights) {
    ASSERT_EQ(w.size(), 3u);
    for (double x : w) {
      EXPECT_GE(x, 0);
      EXPECT_NE(x, 1.0);  // a weight from the inner folds, not the default
    }
  }
  const EngineSummary& consensus = r->engines[2];
  EXPECT_EQ(consensus.cases_all.Total(), 3 * 6);
  EXPECT_EQ(consensus.steps.Total(), 3 * 6 * 24);
  EXPECT_GE(consensus.case_all_accuracy.mean, 0.75);
  ASSERT_EQ(r->tuning.size(), 2u);
  EXPECT_EQ(
      r->tuning[1].grid,
      (std::vector<std::string>{"defaults", "max_depth=6",
                                "max_depth=20,min_samples=1", "balanced=1"}));
  ASSERT_EQ(r->tuning[1].chosen.size(), 3u);
  ASSERT_EQ(r->tuning[1].inner_accuracy[0].size(), 4u);
  for (double a : r->tuning[1].inner_accuracy[0]) EXPECT_GE(a, 0);
  ASSERT_EQ(r->baselines.size(), 2u);
  EXPECT_EQ(r->baselines[0].engine, "normal-bayes");
  EXPECT_EQ(r->baselines[1].engine, "random-trees");
  EXPECT_EQ(r->baselines[1].cases_all.Total(), 3 * 6);
  EXPECT_GE(r->baselines[1].case_all_accuracy.mean, 0.5);
}

}  // namespace
}  // namespace wentwrong::eval
