#include "engine/identify/hmm/hmm_params.h"

#include <cmath>
#include <functional>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "engine/identify/param_keys.h"

namespace wentwrong::hmm {
namespace {

// One key: its help text and how it is stored.
struct Key {
  const char* name;
  const char* help;
  double min;
  double max;
  bool integral;
  std::function<void(HmmParams&, double)> set;
  std::function<double(const HmmParams&)> get;
};

const std::vector<Key>& Keys() {
  static const std::vector<Key>* keys = new std::vector<Key>{
      {"iterations", "Baum-Welch iterations after the labelled fit", 0, 1e6,
       true, [](HmmParams& p, double v) { p.iterations = static_cast<int>(v); },
       [](const HmmParams& p) { return static_cast<double>(p.iterations); }},
      {"tolerance",
       "stop a class model's Baum-Welch below this gain in log-likelihood "
       "per step (nats)",
       0, 1e6, false, [](HmmParams& p, double v) { p.tolerance = v; },
       [](const HmmParams& p) { return p.tolerance; }},
      {"variance_floor", "smallest Gaussian variance (features are scaled)",
       1e-12, 1e6, false,
       [](HmmParams& p, double v) { p.fit.variance_floor = v; },
       [](const HmmParams& p) { return p.fit.variance_floor; }},
      {"probability_floor", "smallest initial or transition probability", 1e-30,
       0.5, false, [](HmmParams& p, double v) { p.fit.probability_floor = v; },
       [](const HmmParams& p) { return p.fit.probability_floor; }},
      {"bernoulli_floor",
       "an indicator's probability stays in [floor, 1 - floor]", 1e-6, 0.5,
       false, [](HmmParams& p, double v) { p.fit.bernoulli_floor = v; },
       [](const HmmParams& p) { return p.fit.bernoulli_floor; }},
      {"safe_model",
       "a model of safe behaviour competes with the class models (it winning "
       "labels every step safe); 0: none, 1: one state over every SAFE step, "
       "2: two safe states fitted on the safe episodes (1 without any)",
       0, 2, true,
       [](HmmParams& p, double v) { p.safe_model = static_cast<int>(v); },
       [](const HmmParams& p) { return static_cast<double>(p.safe_model); }},
      {"detect_indicators",
       "1: 0/1-valued columns get Bernoulli emissions; 0: all Gaussian", 0, 1,
       true, [](HmmParams& p, double v) { p.detect_indicators = v != 0; },
       [](const HmmParams& p) { return p.detect_indicators ? 1.0 : 0.0; }},
      {"categorical_groups",
       "1: one-hot runs of indicators are one categorical each; 0: one "
       "Bernoulli per indicator",
       0, 1, true,
       [](HmmParams& p, double v) { p.categorical_groups = v != 0; },
       [](const HmmParams& p) { return p.categorical_groups ? 1.0 : 0.0; }},
  };
  return *keys;
}

}  // namespace

absl::StatusOr<HmmParams> ParseHmmParams(const ParamMap& params) {
  HmmParams out;
  for (const auto& [name, text] : params) {
    absl::StatusOr<const Key*> found = FindParamKey(Keys(), name, "hmm");
    if (!found.ok()) return found.status();
    const Key* key = *found;
    double value = 0;
    if (!absl::SimpleAtod(text, &value) || !std::isfinite(value) ||
        (key->integral && value != std::floor(value))) {
      return absl::InvalidArgumentError(
          absl::StrCat("hmm parameter ", name, "=\"", text, "\" is not ",
                       key->integral ? "an integer" : "a number"));
    }
    if (value < key->min || value > key->max) {
      return absl::InvalidArgumentError(
          absl::StrCat("hmm parameter ", name, "=", text, " is outside [",
                       key->min, ", ", key->max, "]"));
    }
    key->set(out, value);
  }
  return out;
}

std::vector<std::string> HmmParamsHelp() {
  const HmmParams defaults;
  std::vector<std::string> lines;
  for (const Key& k : Keys()) {
    lines.push_back(absl::StrCat(k.name, " (", k.get(defaults), "): ", k.help));
  }
  return lines;
}

void RecordHmmParams(const HmmParams& params, v1::ModelBundle* bundle) {
  auto& h = *bundle->mutable_hyperparameters();
  for (const Key& k : Keys()) h[k.name] = k.get(params);
}

}  // namespace wentwrong::hmm
