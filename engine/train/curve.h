// The training curve (loss and F-score per epoch) as CSV and as a PNG plot.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "engine/identify/registry.h"

namespace wentwrong::train {

// "epoch,loss,f1,elapsed_seconds" then one line per point.
std::string CurveCsv(const std::vector<TrainProgress>& curve);

// Writes CurveCsv(curve) to `path`. Internal naming the file on error.
[[nodiscard]] absl::Status WriteCurveCsv(
    const std::filesystem::path& path, const std::vector<TrainProgress>& curve);

struct CurvePlotOptions {
  // Image size, pixels (default 800 x 500).
  int width = 800;
  int height = 500;
};

// Plots loss (blue, left axis from 0 to its maximum) and F-score (green,
// right axis 0..1) against the epoch, with axes, ticks, a legend and
// `title`; writes a PNG to `path`. InvalidArgument for an empty curve,
// Internal naming the file if OpenCV cannot write it.
[[nodiscard]] absl::Status WriteCurvePng(
    const std::filesystem::path& path, const std::vector<TrainProgress>& curve,
    const std::string& title, const CurvePlotOptions& options = {});

}  // namespace wentwrong::train
