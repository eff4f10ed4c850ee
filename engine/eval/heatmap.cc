#include "engine/eval/heatmap.h"

#include <algorithm>
#include <cstdio>
#include <exception>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"

namespace wentwrong::eval {
namespace {

constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
const cv::Scalar kInk(30, 30, 30);

int TextWidth(const std::string& text, double scale) {
  int baseline = 0;
  return cv::getTextSize(text, kFont, scale, 1, &baseline).width;
}

void PutCentred(cv::Mat& img, const std::string& text, cv::Point centre,
                double scale, const cv::Scalar& colour, int thickness = 1) {
  int baseline = 0;
  const cv::Size size =
      cv::getTextSize(text, kFont, scale, thickness, &baseline);
  cv::putText(img, text,
              {centre.x - size.width / 2, centre.y + size.height / 2}, kFont,
              scale, colour, thickness, cv::LINE_AA);
}

// The colour of fraction v in [0, 1] under viridis.
cv::Scalar Colour(double v) {
  cv::Mat grey(1, 1, CV_8UC1,
               cv::Scalar(static_cast<int>(std::lround(255 * v))));
  cv::Mat bgr;
  cv::applyColorMap(grey, bgr, cv::COLORMAP_VIRIDIS);
  const cv::Vec3b c = bgr.at<cv::Vec3b>(0, 0);
  return {static_cast<double>(c[0]), static_cast<double>(c[1]),
          static_cast<double>(c[2])};
}

struct Layout {
  int left, top, cell, width, height;
};

void DrawCells(cv::Mat& img, const Layout& at, const ConfusionMatrix& m,
               const std::vector<int>& rows, double scale) {
  const std::vector<std::vector<double>> frac = m.RowNormalised();
  for (size_t r = 0; r < rows.size(); ++r) {
    for (int c = 0; c < m.size(); ++c) {
      const double v = frac[rows[r]][c];
      const cv::Rect cell(at.left + c * at.cell, at.top + r * at.cell, at.cell,
                          at.cell);
      cv::rectangle(img, cell, Colour(v), cv::FILLED);
      cv::rectangle(img, cell, cv::Scalar(255, 255, 255), 1);
      const cv::Scalar ink = v > 0.6 ? kInk : cv::Scalar(255, 255, 255);
      char text[32];
      std::snprintf(text, sizeof(text), "%.2f", v);
      const cv::Point centre(cell.x + at.cell / 2, cell.y + at.cell / 2);
      PutCentred(img, text, centre - cv::Point(0, at.cell / 8), scale * 1.1,
                 ink, 2);
      PutCentred(img, absl::StrCat("(", m.at(rows[r], c), ")"),
                 centre + cv::Point(0, at.cell / 6), scale * 0.9, ink);
    }
  }
}

// The axis names, the column labels above the grid and the row labels to
// its left.
void DrawLabels(cv::Mat& img, const Layout& at,
                const std::vector<std::string>& labels,
                const std::vector<int>& rows, double scale) {
  const int columns = static_cast<int>(labels.size());
  PutCentred(img, "predicted", {at.left + at.cell * columns / 2, 45}, scale,
             kInk);
  PutCentred(img, "gold", {at.left / 2, 68}, scale, kInk);
  for (int c = 0; c < columns; ++c) {
    // A long name is drawn smaller so that it stays within its column.
    const int width = std::max(1, TextWidth(labels[c], scale));
    const double fit = std::min(1.0, (at.cell - 8.0) / width);
    PutCentred(img, labels[c], {at.left + c * at.cell + at.cell / 2, 68},
               scale * fit, kInk);
  }
  for (size_t r = 0; r < rows.size(); ++r) {
    const int y = at.top + static_cast<int>(r) * at.cell + at.cell / 2;
    cv::putText(img, labels[rows[r]],
                {at.left - 8 - TextWidth(labels[rows[r]], scale), y + 5}, kFont,
                scale, kInk, 1, cv::LINE_AA);
  }
}

}  // namespace

absl::Status WriteConfusionHeatmap(const std::filesystem::path& path,
                                   const ConfusionMatrix& m,
                                   const std::vector<std::string>& labels,
                                   const std::string& title,
                                   const HeatmapOptions& options) {
  if (m.size() == 0 || static_cast<int>(labels.size()) != m.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": ", labels.size(), " labels for a ",
                     m.size(), "-class matrix"));
  }
  std::vector<int> rows;
  for (int r = 0; r < m.size(); ++r) {
    if (!options.skip_empty_rows || m.RowTotal(r) > 0) rows.push_back(r);
  }
  if (rows.empty()) rows.push_back(0);
  const double scale = options.font_scale;
  int label_width = 0;
  for (const std::string& l : labels) {
    label_width = std::max(label_width, TextWidth(l, scale));
  }
  Layout at;
  at.cell = std::max(40, options.cell_pixels);
  at.left = label_width + 50;
  at.top = 80;
  at.width = at.left + at.cell * m.size() + 20;
  at.width = std::max(at.width, TextWidth(title, scale * 1.2) + 40);
  at.height = at.top + at.cell * static_cast<int>(rows.size()) + 20;
  try {
    cv::Mat img(at.height, at.width, CV_8UC3, cv::Scalar(255, 255, 255));
    PutCentred(img, title, {at.width / 2, 20}, scale * 1.2, kInk, 1);
    DrawLabels(img, at, labels, rows, scale);
    DrawCells(img, at, m, rows, scale);
    if (!cv::imwrite(path.string(), img)) {
      return absl::InternalError(
          absl::StrCat(path.string(), ": OpenCV could not write the image"));
    }
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat(path.string(), ": ", e.what()));
  }
  return absl::OkStatus();
}

}  // namespace wentwrong::eval
