#include "engine/train/curve.h"

#include <algorithm>
#include <cstdio>
#include <exception>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace wentwrong::train {
namespace {

constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
const cv::Scalar kInk(40, 40, 40);
const cv::Scalar kLoss(200, 90, 20);  // blue (BGR)
const cv::Scalar kF1(40, 160, 40);    // green
constexpr int kLeft = 70, kRight = 70, kTop = 50, kBottom = 60;

struct Frame {
  int x0, y0, x1, y1;  // plot area corners: (x0, y1) bottom left
  double max_epoch, max_loss;
  cv::Point At(double epoch, double v, double vmax) const {
    const double fx = max_epoch > 1 ? (epoch - 1) / (max_epoch - 1) : 0.5;
    const double fy = vmax > 0 ? std::clamp(v / vmax, 0.0, 1.0) : 0.0;
    return {x0 + static_cast<int>(fx * (x1 - x0)),
            y1 - static_cast<int>(fy * (y1 - y0))};
  }
};

void Text(cv::Mat& img, const std::string& s, cv::Point at,
          const cv::Scalar& colour, double scale = 0.45) {
  cv::putText(img, s, at, kFont, scale, colour, 1, cv::LINE_AA);
}

void DrawAxes(cv::Mat& img, const Frame& f) {
  cv::rectangle(img, {f.x0, f.y0}, {f.x1, f.y1}, kInk, 1);
  for (int i = 0; i <= 5; ++i) {
    const double frac = i / 5.0;
    const int y = f.y1 - static_cast<int>(frac * (f.y1 - f.y0));
    cv::line(img, {f.x0 - 4, y}, {f.x0, y}, kInk);
    cv::line(img, {f.x1, y}, {f.x1 + 4, y}, kInk);
    cv::line(img, {f.x0 + 1, y}, {f.x1 - 1, y}, cv::Scalar(225, 225, 225));
    Text(img, absl::StrFormat("%.3g", frac * f.max_loss), {8, y + 4}, kLoss);
    Text(img, absl::StrFormat("%.1f", frac), {f.x1 + 8, y + 4}, kF1);
    const double epoch = 1 + frac * (f.max_epoch - 1);
    const int x = f.x0 + static_cast<int>(frac * (f.x1 - f.x0));
    cv::line(img, {x, f.y1}, {x, f.y1 + 4}, kInk);
    Text(img, absl::StrFormat("%.0f", epoch), {x - 10, f.y1 + 20}, kInk);
  }
  Text(img, "epoch", {(f.x0 + f.x1) / 2 - 20, f.y1 + 42}, kInk, 0.5);
}

void DrawLegend(cv::Mat& img, const Frame& f) {
  const int x = f.x1 - 150, y = f.y0 + 12;
  cv::rectangle(img, {x - 8, y - 6}, {f.x1 - 8, y + 40},
                cv::Scalar(255, 255, 255), cv::FILLED);
  cv::rectangle(img, {x - 8, y - 6}, {f.x1 - 8, y + 40}, kInk, 1);
  cv::line(img, {x, y + 6}, {x + 30, y + 6}, kLoss, 2);
  Text(img, "loss (left)", {x + 38, y + 10}, kInk);
  cv::line(img, {x, y + 26}, {x + 30, y + 26}, kF1, 2);
  Text(img, "F-score (right)", {x + 38, y + 30}, kInk);
}

}  // namespace

std::string CurveCsv(const std::vector<TrainProgress>& curve) {
  std::string out = "epoch,loss,f1,elapsed_seconds\n";
  for (const TrainProgress& p : curve) {
    absl::StrAppend(&out, absl::StrFormat("%d,%.6g,%.6g,%.3f\n", p.epoch,
                                          p.loss, p.f1, p.elapsed_seconds));
  }
  return out;
}

absl::Status WriteCurveCsv(const std::filesystem::path& path,
                           const std::vector<TrainProgress>& curve) {
  std::ofstream out(path, std::ios::trunc);
  if (!(out << CurveCsv(curve)) || !out.flush()) {
    return absl::InternalError(absl::StrCat(path.string(), ": cannot write"));
  }
  return absl::OkStatus();
}

absl::Status WriteCurvePng(const std::filesystem::path& path,
                           const std::vector<TrainProgress>& curve,
                           const std::string& title,
                           const CurvePlotOptions& options) {
  if (curve.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": empty training curve"));
  }
  const int w = std::max(options.width, kLeft + kRight + 100);
  const int h = std::max(options.height, kTop + kBottom + 100);
  Frame f{kLeft, kTop, w - kRight, h - kBottom, 1, 0};
  for (const TrainProgress& p : curve) {
    f.max_epoch = std::max(f.max_epoch, static_cast<double>(p.epoch));
    f.max_loss = std::max(f.max_loss, p.loss);
  }
  if (f.max_loss <= 0) f.max_loss = 1;
  try {
    cv::Mat img(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
    Text(img, title, {kLeft, 30}, kInk, 0.6);
    DrawAxes(img, f);
    std::vector<cv::Point> loss, f1;
    for (const TrainProgress& p : curve) {
      loss.push_back(f.At(p.epoch, p.loss, f.max_loss));
      f1.push_back(f.At(p.epoch, p.f1, 1.0));
    }
    cv::polylines(img, loss, false, kLoss, 2, cv::LINE_AA);
    cv::polylines(img, f1, false, kF1, 2, cv::LINE_AA);
    DrawLegend(img, f);
    if (!cv::imwrite(path.string(), img)) {
      return absl::InternalError(
          absl::StrCat(path.string(), ": OpenCV could not write the image"));
    }
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat(path.string(), ": ", e.what()));
  }
  return absl::OkStatus();
}

}  // namespace wentwrong::train
