#include "engine/identify/forest/forest_train.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/identify/train_scores.h"
#include "opencv2/core.hpp"
#include "opencv2/ml.hpp"

namespace wentwrong::forest {
namespace {

absl::Status CheckData(const TrainingSet& data) {
  const int classes = static_cast<int>(data.classes.size());
  if (classes < 2) {
    return absl::InvalidArgumentError("forest: fewer than two classes");
  }
  if (data.num_features < 1) {
    return absl::InvalidArgumentError("forest: no features");
  }
  int64_t steps = 0;
  for (const LabelledSequence& s : data.sequences) {
    if (s.x.cols() != data.num_features ||
        s.x.rows() != static_cast<Eigen::Index>(s.y.size())) {
      return absl::InvalidArgumentError(
          absl::StrCat("forest: sequence ", s.id, " has ", s.x.rows(), " x ",
                       s.x.cols(), " features and ", s.y.size(), " labels"));
    }
    for (size_t t = 0; t < s.y.size(); ++t) {
      if (s.y[t] < 0 || s.y[t] >= classes) {
        return absl::InvalidArgumentError(absl::StrCat(
            "forest: sequence ", s.id, " step ", t, " has label ", s.y[t]));
      }
    }
    steps += s.x.rows();
  }
  if (steps == 0) return absl::InvalidArgumentError("forest: no steps");
  return absl::OkStatus();
}

// Copies OpenCV's trees, folding `inversed` splits into swapped children.
absl::StatusOr<ForestModel> Flatten(const cv::ml::RTrees& rtrees,
                                    int num_features, int num_classes) {
  ForestModel f;
  f.num_features = num_features;
  f.num_classes = num_classes;
  const std::vector<cv::ml::DTrees::Node>& nodes = rtrees.getNodes();
  const std::vector<cv::ml::DTrees::Split>& splits = rtrees.getSplits();
  for (int root : rtrees.getRoots()) f.roots.push_back(root);
  for (const cv::ml::DTrees::Node& node : nodes) {
    if (node.split < 0) {
      f.var.push_back(-1);
      f.threshold.push_back(0);
      f.left.push_back(-1);
      f.right.push_back(-1);
      f.leaf_class.push_back(static_cast<int32_t>(std::lround(node.value)));
      continue;
    }
    // Every input is declared ordered, so every split is a threshold.
    const cv::ml::DTrees::Split& split = splits.at(node.split);
    f.var.push_back(split.varIdx);
    f.threshold.push_back(split.c);
    f.left.push_back(split.inversed ? node.right : node.left);
    f.right.push_back(split.inversed ? node.left : node.right);
    f.leaf_class.push_back(-1);
  }
  WW_RETURN_IF_ERROR(CheckForest(f));
  return f;
}

// The flattened forest must vote exactly as OpenCV's on (up to 500 of) the
// training rows: a check that the copy read OpenCV's trees right.
absl::Status CheckAgainstOpenCv(const cv::ml::RTrees& rtrees,
                                const ForestModel& forest,
                                const cv::Mat& samples) {
  const int step = std::max(1, samples.rows / 500);
  std::vector<float> probs(static_cast<size_t>(forest.num_classes));
  for (int r = 0; r < samples.rows; r += step) {
    cv::Mat votes;
    rtrees.getVotes(samples.row(r), votes, 0);
    forest.Predict(samples.ptr<float>(r), probs.data());
    std::vector<int> ours(probs.size());
    for (size_t k = 0; k < probs.size(); ++k) {
      ours[k] = static_cast<int>(std::lround(probs[k] * forest.num_trees()));
    }
    std::vector<int> theirs(probs.size(), 0);
    for (int c = 0; c < votes.cols; ++c) {
      const int label = votes.at<int>(0, c);
      if (label >= 0 && label < forest.num_classes) {
        theirs[static_cast<size_t>(label)] = votes.at<int>(1, c);
      }
    }
    if (ours != theirs) {
      return absl::InternalError(absl::StrCat(
          "forest: the flattened trees vote differently from OpenCV's on "
          "training row ",
          r));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<ForestModel> FitForest(const TrainingSet& data,
                                      const ForestParams& params) {
  WW_RETURN_IF_ERROR(CheckData(data));
  const int classes = static_cast<int>(data.classes.size());
  int64_t steps = 0;
  for (const LabelledSequence& s : data.sequences) steps += s.x.rows();
  const int64_t stride = (steps + params.max_steps - 1) / params.max_steps;
  const int rows = static_cast<int>((steps + stride - 1) / stride);
  cv::Mat samples(rows, data.num_features, CV_32F);
  cv::Mat responses(rows, 1, CV_32S);
  std::vector<double> counts(static_cast<size_t>(classes), 0);
  int64_t index = 0;
  int row = 0;
  for (const LabelledSequence& s : data.sequences) {
    for (Eigen::Index t = 0; t < s.x.rows(); ++t, ++index) {
      if (index % stride != 0) continue;
      for (int j = 0; j < data.num_features; ++j) {
        samples.at<float>(row, j) = s.x(t, j);
      }
      responses.at<int>(row, 0) = s.y[static_cast<size_t>(t)];
      counts[static_cast<size_t>(s.y[static_cast<size_t>(t)])] += 1;
      ++row;
    }
  }
  try {
    cv::Ptr<cv::ml::RTrees> rtrees = cv::ml::RTrees::create();
    rtrees->setMaxDepth(params.max_depth);
    rtrees->setMinSampleCount(params.min_samples);
    rtrees->setActiveVarCount(params.active_vars);
    rtrees->setRegressionAccuracy(0);
    rtrees->setUseSurrogates(false);
    rtrees->setCVFolds(0);
    rtrees->setCalculateVarImportance(false);
    rtrees->setTermCriteria(
        cv::TermCriteria(cv::TermCriteria::MAX_ITER, params.trees, 0));
    if (params.balanced) {
      // OpenCV's priors: the weight of each class's steps in the splits.
      cv::Mat priors(1, classes, CV_32F);
      for (int k = 0; k < classes; ++k) {
        priors.at<float>(0, k) =
            counts[k] > 0 ? static_cast<float>(rows / (classes * counts[k]))
                          : 0.0f;
      }
      rtrees->setPriors(priors);
    }
    cv::Mat var_type(data.num_features + 1, 1, CV_8U,
                     cv::Scalar(cv::ml::VAR_ORDERED));
    var_type.at<uchar>(data.num_features, 0) = cv::ml::VAR_CATEGORICAL;
    cv::Ptr<cv::ml::TrainData> train = cv::ml::TrainData::create(
        samples, cv::ml::ROW_SAMPLE, responses, cv::noArray(), cv::noArray(),
        cv::noArray(), var_type);
    if (!rtrees->train(train)) {
      return absl::InternalError("forest: OpenCV's random trees did not train");
    }
    WW_ASSIGN_OR_RETURN(ForestModel forest,
                        Flatten(*rtrees, data.num_features, classes));
    WW_RETURN_IF_ERROR(CheckAgainstOpenCv(*rtrees, forest, samples));
    return forest;
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("forest: OpenCV: ", e.what()));
  }
}

absl::StatusOr<TrainResult> TrainForest(const TrainingSet& data,
                                        const TrainOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  WW_ASSIGN_OR_RETURN(ForestParams params, ParseForestParams(options.params));
  WW_ASSIGN_OR_RETURN(ForestModel forest, FitForest(data, params));
  const int classes = static_cast<int>(data.classes.size());
  std::vector<int64_t> confusion(static_cast<size_t>(classes) * classes, 0);
  std::vector<float> probs(static_cast<size_t>(classes));
  int64_t right = 0, steps = 0;
  for (const LabelledSequence& s : data.sequences) {
    for (Eigen::Index t = 0; t < s.x.rows(); ++t) {
      forest.Predict(s.x.row(t).data(), probs.data());
      const int pred = static_cast<int>(
          std::max_element(probs.begin(), probs.end()) - probs.begin());
      const int gold = s.y[static_cast<size_t>(t)];
      ++confusion[static_cast<size_t>(gold) * classes + pred];
      right += pred == gold;
      ++steps;
    }
  }
  TrainResult result;
  result.bundle.set_engine("forest");
  for (const std::string& c : data.classes) result.bundle.add_classes(c);
  WriteForest(forest, &result.bundle);
  RecordForestParams(params, &result.bundle);
  TrainProgress p;
  p.epoch = 1;
  p.epochs = 1;
  p.loss = 1.0 - static_cast<double>(right) / static_cast<double>(steps);
  p.f1 = MacroF1(confusion, classes);
  p.elapsed_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  result.curve.push_back(p);
  if (options.progress) options.progress(p);
  return result;
}

}  // namespace wentwrong::forest
