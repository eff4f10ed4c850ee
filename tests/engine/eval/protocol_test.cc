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
  ASSERT_EQ(r->engines.size(), 2u);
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

}  // namespace
}  // namespace wentwrong::eval
