// Confusion matrices drawn as PNG heatmaps (OpenCV).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "engine/eval/metrics.h"

namespace wentwrong::eval {

struct HeatmapOptions {
  // Side of one cell, pixels (default 110).
  int cell_pixels = 110;
  // Scale of OpenCV's Hershey simplex font for labels and values (default
  // 0.5; cell values use it, the title 1.2 times it).
  double font_scale = 0.5;
  // Leave out rows without counts (default false), e.g. the safe row of a
  // case matrix over anomalous episodes only.
  bool skip_empty_rows = false;
};

// Draws `m` with rows = gold and columns = predicted: each cell coloured by
// its row-normalised fraction (viridis, 0 dark to 1 bright) and labelled
// with the fraction and the count; class names along both axes and `title`
// above. Writes a PNG to `path`. InvalidArgument if labels.size() differs
// from m.size() or the matrix is empty; Internal naming the file if OpenCV
// cannot write it.
[[nodiscard]] absl::Status WriteConfusionHeatmap(
    const std::filesystem::path& path, const ConfusionMatrix& m,
    const std::vector<std::string>& labels, const std::string& title,
    const HeatmapOptions& options = {});

}  // namespace wentwrong::eval
