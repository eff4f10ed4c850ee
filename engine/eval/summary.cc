#include "engine/eval/summary.h"

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"

namespace wentwrong::eval {
namespace {

// Mean of the means and mean of the standard deviations of the classes that
// were present in at least one split.
MeanStd AverageOverClasses(const std::vector<MeanStd>& per_class) {
  MeanStd out;
  int count = 0;
  for (const MeanStd& m : per_class) {
    if (m.n == 0) continue;
    out.mean += m.mean;
    out.std += m.std;
    out.n = std::max(out.n, m.n);
    ++count;
  }
  if (count > 0) {
    out.mean /= count;
    out.std /= count;
  }
  return out;
}

std::vector<double> SplitAccuracies(const std::vector<SplitOutcome>& splits,
                                    bool all) {
  std::vector<double> out;
  for (const SplitOutcome& s : splits) {
    const ConfusionMatrix& m = all ? s.cases_all : s.cases;
    if (m.Total() == 0) continue;
    out.push_back(static_cast<double>(m.Correct()) /
                  static_cast<double>(m.Total()));
  }
  return out;
}

// One metric triple per split.
struct Series {
  std::vector<double> precision, recall, f1;
  void Add(double p, double r, double f) {
    precision.push_back(p);
    recall.push_back(r);
    f1.push_back(f);
  }
  MetricSummary Summary() const {
    return {Summarise(precision), Summarise(recall), Summarise(f1)};
  }
};

}  // namespace

absl::StatusOr<EngineSummary> SummariseEngine(
    const std::string& engine, int num_classes,
    std::vector<SplitOutcome> splits) {
  if (splits.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(engine, ": no split outcomes to summarise"));
  }
  EngineSummary out;
  out.engine = engine;
  out.steps = ConfusionMatrix(num_classes);
  out.cases = ConfusionMatrix(num_classes);
  out.cases_all = ConfusionMatrix(num_classes);
  std::vector<Series> per_class(num_classes);
  Series macro;
  std::vector<double> seconds;
  for (const SplitOutcome& s : splits) {
    WW_RETURN_IF_ERROR(out.steps.Merge(s.steps));
    WW_RETURN_IF_ERROR(out.cases.Merge(s.cases));
    WW_RETURN_IF_ERROR(out.cases_all.Merge(s.cases_all));
    seconds.push_back(s.train_seconds);
    ClassScores sum;
    int present = 0;
    const std::vector<ClassScores> scores = ScoreClasses(s.steps);
    for (int c = 0; c < num_classes; ++c) {
      if (!scores[c].present) continue;
      per_class[c].Add(scores[c].precision, scores[c].recall, scores[c].f1);
      sum.precision += scores[c].precision;
      sum.recall += scores[c].recall;
      sum.f1 += scores[c].f1;
      ++present;
    }
    if (present > 0) {
      macro.Add(sum.precision / present, sum.recall / present,
                sum.f1 / present);
    }
  }
  std::vector<MeanStd> cp, cr, cf;
  for (const Series& series : per_class) {
    out.classes.push_back(series.Summary());
    cp.push_back(out.classes.back().precision);
    cr.push_back(out.classes.back().recall);
    cf.push_back(out.classes.back().f1);
  }
  out.overall = {AverageOverClasses(cp), AverageOverClasses(cr),
                 AverageOverClasses(cf)};
  out.overall_per_split = macro.Summary();
  out.case_accuracy = Summarise(SplitAccuracies(splits, /*all=*/false));
  out.case_all_accuracy = Summarise(SplitAccuracies(splits, /*all=*/true));
  out.train_seconds = Summarise(seconds);
  out.splits = std::move(splits);
  return out;
}

}  // namespace wentwrong::eval
