#include "engine/identify/train_scores.h"

#include <cstddef>

namespace wentwrong {

double MacroF1(const std::vector<int64_t>& confusion, int classes) {
  double sum = 0.0;
  int counted = 0;
  for (int c = 0; c < classes; ++c) {
    int64_t gold = 0;
    int64_t pred = 0;
    for (int k = 0; k < classes; ++k) {
      gold += confusion[static_cast<size_t>(c) * classes + k];
      pred += confusion[static_cast<size_t>(k) * classes + c];
    }
    if (gold + pred == 0) continue;
    const int64_t tp = confusion[static_cast<size_t>(c) * (classes + 1)];
    sum += 2.0 * static_cast<double>(tp) / static_cast<double>(gold + pred);
    ++counted;
  }
  return counted == 0 ? 0.0 : sum / counted;
}

}  // namespace wentwrong
