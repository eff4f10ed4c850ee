#include "engine/identify/consensus.h"

#include <algorithm>
#include <cmath>

namespace wentwrong {

double ConsensusWeight(int right, int total, int num_classes) {
  if (total <= 0) return 1.0;
  const double p = (right + 1.0) / (total + 2.0);
  const double k = std::max(2, num_classes);
  return std::max(0.0, std::log(p * (k - 1) / (1 - p)));
}

int ConsensusCause(const std::vector<int>& causes,
                   const std::vector<double>& weights, int num_classes,
                   const ConsensusOptions& options) {
  if (causes.empty() || num_classes < 1) return -1;
  bool any_weight = false;
  for (size_t e = 0; e < causes.size() && e < weights.size(); ++e) {
    any_weight = any_weight || weights[e] > 0;
  }
  const bool weighted = options.weighted && any_weight;
  auto weight = [&](size_t e) {
    return weighted ? (e < weights.size() ? weights[e] : 0.0) : 1.0;
  };
  std::vector<double> score(static_cast<size_t>(num_classes), 0.0);
  for (size_t e = 0; e < causes.size(); ++e) {
    if (causes[e] >= 0 && causes[e] < num_classes) {
      score[static_cast<size_t>(causes[e])] += weight(e);
    }
  }
  const double top = *std::max_element(score.begin(), score.end());
  int best = -1;
  double best_weight = -1;
  for (size_t e = 0; e < causes.size(); ++e) {
    const int c = causes[e];
    if (c < 0 || c >= num_classes || score[static_cast<size_t>(c)] != top) {
      continue;
    }
    if (weight(e) > best_weight) {
      best = c;
      best_weight = weight(e);
    }
  }
  return best;
}

}  // namespace wentwrong
