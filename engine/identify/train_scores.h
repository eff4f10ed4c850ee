// Scores the trainers report on their training steps.
#pragma once

#include <cstdint>
#include <vector>

namespace wentwrong {

// Macro F-score of a row-major classes x classes step confusion matrix
// (row: gold, column: predicted), over the classes that occur as gold or
// predicted; 0 when none does.
double MacroF1(const std::vector<int64_t>& confusion, int classes);

}  // namespace wentwrong
