#include "engine/train/curve.h"

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace wentwrong::train {
namespace {

std::vector<TrainProgress> Curve() {
  std::vector<TrainProgress> c;
  for (int e = 1; e <= 50; ++e) {
    c.push_back({e, 50, 2.0 / e, 1.0 - 1.0 / e, 0.1 * e, 0.1 * (50 - e)});
  }
  return c;
}

TEST(CurveTest, CsvHasAHeaderAndALinePerEpoch) {
  const std::string csv = CurveCsv(Curve());
  EXPECT_EQ(csv.rfind("epoch,loss,f1,elapsed_seconds\n1,2,0,0.100\n", 0), 0u);
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 51);
}

TEST(CurveTest, PngIsWrittenAndReadable) {
  const auto path = std::filesystem::temp_directory_path() /
                    ("ww_curve_test_" + std::to_string(::getpid()) + ".png");
  CurvePlotOptions options;
  options.width = 640;
  options.height = 400;
  ASSERT_TRUE(WriteCurvePng(path, Curve(), "test", options).ok());
  const cv::Mat img = cv::imread(path.string());
  ASSERT_FALSE(img.empty());
  EXPECT_EQ(img.cols, 640);
  EXPECT_EQ(img.rows, 400);
  // Something besides white was drawn.
  cv::Mat grey;
  cv::extractChannel(img, grey, 0);
  EXPECT_LT(cv::mean(grey)[0], 254);
  std::filesystem::remove(path);
  EXPECT_FALSE(WriteCurvePng(path, {}, "empty").ok());
}

}  // namespace
}  // namespace wentwrong::train
