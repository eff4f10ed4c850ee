#include "engine/eval/baseline.h"

#include <algorithm>
#include <cmath>
#include <memory>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/features/encoder.h"
#include "opencv2/core.hpp"
#include "opencv2/ml.hpp"

namespace wentwrong::eval {
namespace {

constexpr int kSummaries = 6;

absl::StatusOr<cv::Mat> Vectors(const FeatureEncoder& encoder,
                                const Dataset& dataset,
                                const std::vector<int>& episodes, int points) {
  const int width = encoder.size() * (kSummaries + points);
  cv::Mat out(static_cast<int>(episodes.size()), width, CV_32F);
  for (size_t i = 0; i < episodes.size(); ++i) {
    WW_ASSIGN_OR_RETURN(FeatureMatrix x,
                        EncodeEpisode(encoder, dataset.episodes[episodes[i]]));
    if (x.rows() == 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("baseline: episode ",
                       dataset.episodes[episodes[i]].info.id(), " is empty"));
    }
    const std::vector<float> v = EpisodeVector(x, points);
    std::copy(v.begin(), v.end(), out.ptr<float>(static_cast<int>(i)));
  }
  return out;
}

cv::Mat Responses(const std::vector<int>& gold) {
  cv::Mat r(static_cast<int>(gold.size()), 1, CV_32S);
  for (size_t i = 0; i < gold.size(); ++i) {
    r.at<int>(static_cast<int>(i), 0) = gold[i];
  }
  return r;
}

}  // namespace

std::vector<float> EpisodeVector(const FeatureMatrix& x, int points) {
  const Eigen::Index t_count = x.rows();
  std::vector<float> v;
  v.reserve(static_cast<size_t>(x.cols() * (kSummaries + points)));
  for (Eigen::Index j = 0; j < x.cols(); ++j) {
    double sum = 0, sq = 0;
    float lo = x(0, j), hi = x(0, j);
    for (Eigen::Index t = 0; t < t_count; ++t) {
      sum += x(t, j);
      sq += static_cast<double>(x(t, j)) * x(t, j);
      lo = std::min(lo, x(t, j));
      hi = std::max(hi, x(t, j));
    }
    const double mean = sum / t_count;
    v.push_back(static_cast<float>(mean));
    v.push_back(static_cast<float>(
        std::sqrt(std::max(0.0, sq / t_count - mean * mean))));
    v.push_back(lo);
    v.push_back(hi);
    v.push_back(x(0, j));
    v.push_back(x(t_count - 1, j));
    for (int p = 0; p < points; ++p) {
      const double at =
          points == 1 ? 0 : p * static_cast<double>(t_count - 1) / (points - 1);
      const Eigen::Index a = static_cast<Eigen::Index>(std::floor(at));
      const Eigen::Index b = std::min<Eigen::Index>(a + 1, t_count - 1);
      const double w = at - a;
      v.push_back(static_cast<float>((1 - w) * x(a, j) + w * x(b, j)));
    }
  }
  return v;
}

absl::StatusOr<std::vector<BaselineOutcome>> RunBaselines(
    const Dataset& dataset, const std::vector<int>& train,
    const std::vector<int>& train_gold, const std::vector<int>& test,
    const std::vector<int>& gold, const BaselineOptions& options) {
  if (options.points < 1 || options.trees < 1) {
    return absl::InvalidArgumentError(
        "baseline: points and trees must be at least 1");
  }
  if (train.empty() || train.size() != train_gold.size() ||
      test.size() != gold.size()) {
    return absl::InvalidArgumentError("baseline: bad episode lists");
  }
  std::vector<const Episode*> fit;
  for (int i : train) fit.push_back(&dataset.episodes[i]);
  FitSchemaOptions plain;
  plain.generic_encoder = "generic/v1";
  WW_ASSIGN_OR_RETURN(v1::FeatureSchema schema,
                      FitSchema(dataset.info, fit, plain));
  WW_ASSIGN_OR_RETURN(std::unique_ptr<FeatureEncoder> encoder,
                      FeatureEncoder::Create(schema));
  WW_ASSIGN_OR_RETURN(cv::Mat x_train,
                      Vectors(*encoder, dataset, train, options.points));
  WW_ASSIGN_OR_RETURN(cv::Mat x_test,
                      Vectors(*encoder, dataset, test, options.points));
  const int classes = dataset.info.classes_size();
  std::vector<BaselineOutcome> out;
  try {
    cv::Ptr<cv::ml::TrainData> data = cv::ml::TrainData::create(
        x_train, cv::ml::ROW_SAMPLE, Responses(train_gold));
    cv::Ptr<cv::ml::NormalBayesClassifier> bayes =
        cv::ml::NormalBayesClassifier::create();
    cv::Ptr<cv::ml::RTrees> trees = cv::ml::RTrees::create();
    trees->setMaxDepth(16);
    trees->setMinSampleCount(1);
    trees->setActiveVarCount(0);
    trees->setTermCriteria(
        cv::TermCriteria(cv::TermCriteria::MAX_ITER, options.trees, 0));
    const cv::Ptr<cv::ml::StatModel> models[] = {bayes, trees};
    for (size_t m = 0; m < std::size(models); ++m) {
      BaselineOutcome& o = out.emplace_back();
      o.name = kBaselineNames[m];
      o.cases = ConfusionMatrix(classes);
      o.cases_all = ConfusionMatrix(classes);
      if (!models[m]->train(data)) {
        return absl::InternalError(
            absl::StrCat("baseline ", o.name, " did not train"));
      }
      for (size_t i = 0; i < test.size(); ++i) {
        int predicted = static_cast<int>(
            std::lround(models[m]->predict(x_test.row(static_cast<int>(i)))));
        if (predicted < 0 || predicted >= classes) predicted = 0;
        WW_RETURN_IF_ERROR(o.cases_all.Add(gold[i], predicted));
        if (gold[i] != kSafeClass) {
          WW_RETURN_IF_ERROR(o.cases.Add(gold[i], predicted));
        }
      }
    }
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("baseline: OpenCV: ", e.what()));
  }
  return out;
}

}  // namespace wentwrong::eval
