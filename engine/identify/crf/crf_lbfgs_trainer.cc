#include "engine/identify/crf/crf_lbfgs_trainer.h"

#include <lbfgs.h>

#include <algorithm>
#include <chrono>
#include <memory>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/identify/crf/crf_objective.h"

namespace wentwrong::crf {
namespace {

struct Run {
  CrfObjective* objective;
  const LbfgsOptions* options;
  const ProgressFn* progress;
  std::vector<TrainProgress>* curve;
  int steps;
  std::chrono::steady_clock::time_point start;
};

lbfgsfloatval_t Evaluate(void* instance, const lbfgsfloatval_t* x,
                         lbfgsfloatval_t* g, const int n,
                         const lbfgsfloatval_t step) {
  return static_cast<Run*>(instance)->objective->Evaluate(x, g);
}

// liblbfgs calls this after each iteration's line search, whose last
// evaluation was at x: the objective's confusion matrix belongs to x.
int Progress(void* instance, const lbfgsfloatval_t* x, const lbfgsfloatval_t* g,
             const lbfgsfloatval_t fx, const lbfgsfloatval_t xnorm,
             const lbfgsfloatval_t gnorm, const lbfgsfloatval_t step, int n,
             int k, int ls) {
  Run& run = *static_cast<Run*>(instance);
  TrainProgress p;
  p.epoch = k;
  p.epochs = run.options->max_iterations;
  p.loss = fx / std::max(1, run.steps);
  p.f1 = MacroF1(run.objective->confusion(), run.objective->shape().num_labels);
  p.elapsed_seconds = std::chrono::duration<double>(
                          std::chrono::steady_clock::now() - run.start)
                          .count();
  p.remaining_seconds = p.elapsed_seconds / k * std::max(0, p.epochs - k);
  if (run.curve != nullptr) run.curve->push_back(p);
  if (*run.progress) (*run.progress)(p);
  return 0;
}

bool EndsNormally(int code) {
  switch (code) {
    case LBFGS_SUCCESS:
    case LBFGS_STOP:
    case LBFGS_ALREADY_MINIMIZED:
    case LBFGSERR_MAXIMUMITERATION:
    case LBFGSERR_ROUNDING_ERROR:
    case LBFGSERR_MAXIMUMLINESEARCH:
    case LBFGSERR_MINIMUMSTEP:
    case LBFGSERR_MAXIMUMSTEP:
    case LBFGSERR_INCREASEGRADIENT:
      return true;
    default:
      return false;
  }
}

absl::Status Validate(const LbfgsOptions& options) {
  if (options.c2 < 0 || options.max_iterations < 1 || !(options.epsilon > 0) ||
      options.past < 0 || options.delta < 0 || options.memories < 1 ||
      options.max_linesearch < 1 || options.threads < 1) {
    return absl::InvalidArgumentError(
        "L-BFGS options out of range: need c2 >= 0, max_iterations >= 1, "
        "epsilon > 0, past >= 0, delta >= 0, memories >= 1, "
        "max_linesearch >= 1, threads >= 1");
  }
  return absl::OkStatus();
}

lbfgs_parameter_t Parameters(const LbfgsOptions& options) {
  lbfgs_parameter_t param;
  lbfgs_parameter_init(&param);
  param.m = options.memories;
  param.epsilon = options.epsilon;
  param.past = options.past;
  param.delta = options.delta;
  param.max_iterations = options.max_iterations;
  param.max_linesearch = options.max_linesearch;
  param.linesearch = LBFGS_LINESEARCH_MORETHUENTE;
  return param;
}

}  // namespace

absl::StatusOr<std::vector<double>> TrainLbfgs(
    const AttributeSequences& data, const LbfgsOptions& options,
    const ProgressFn& progress, std::vector<TrainProgress>* curve) {
  WW_RETURN_IF_ERROR(Validate(options));
  if (data.num_steps() == 0) {
    return absl::InvalidArgumentError("no training steps");
  }
  CrfObjective objective(data, {.c2 = options.c2, .threads = options.threads});
  const int n = static_cast<int>(objective.dimension());
  std::unique_ptr<lbfgsfloatval_t, void (*)(lbfgsfloatval_t*)> x(
      lbfgs_malloc(n), lbfgs_free);
  if (x == nullptr) return absl::ResourceExhaustedError("lbfgs_malloc");
  std::fill(x.get(), x.get() + n, 0.0);

  lbfgs_parameter_t param = Parameters(options);
  Run run{&objective, &options,         &progress,
          curve,      data.num_steps(), std::chrono::steady_clock::now()};
  lbfgsfloatval_t fx = 0;
  const int code = lbfgs(n, x.get(), &fx, Evaluate, Progress, &run, &param);
  if (!EndsNormally(code)) {
    if (code >= LBFGSERR_INVALID_N &&
        code <= LBFGSERR_INVALID_ORTHANTWISE_END) {
      return absl::InvalidArgumentError(
          absl::StrCat("liblbfgs refused its parameters (code ", code, ")"));
    }
    return absl::InternalError(
        absl::StrCat("liblbfgs failed with code ", code));
  }
  return std::vector<double>(x.get(), x.get() + n);
}

}  // namespace wentwrong::crf
