// Speed of the CRF engines' inner loops on data of the default data set's
// size: one objective-and-gradient evaluation (what every L-BFGS line-search
// step costs) and one AROW epoch, in microseconds per step and milliseconds
// per pass, the figures CRFsuite reports for the same work.
//
//   crf_objective_bench [--repeats N] [--epochs N] [--train]
//                       [--export-crfsuite FILE]
//
// --repeats N  objective evaluations timed per thread count (default 30)
// --epochs N   AROW epochs timed (default 20)
// --train      also trains crf-lbfgs and crf-arow with their defaults and
//              reports the training time and the training accuracy
// --export-crfsuite FILE  writes the synthetic training set's attributes in
//              CRFsuite's text format, so that `crfsuite learn` can be timed
//              on exactly the same binary features
//
// Synthetic data: 96 episodes of 270..330 steps (the 80% training share of
// the 120-episode default set), 4 labels (safe until an onset, then one of
// three causes), 39 continuous features in 6 quantile bins plus the bias:
// exactly 40 active attributes a step. If WENTWRONG_BENCH_DATA names a data
// set folder, its encoded features are timed as well.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include <fstream>

#include "absl/strings/str_cat.h"
#include "engine/data/dataset.h"
#include "engine/features/encoder.h"
#include "engine/identify/crf/crf_arow_trainer.h"
#include "engine/identify/crf/crf_export.h"
#include "engine/identify/crf/crf_features.h"
#include "engine/identify/crf/crf_lbfgs_trainer.h"
#include "engine/identify/crf/crf_objective.h"

namespace wentwrong::crf {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

TrainingSet Synthetic(uint64_t seed) {
  constexpr int kEpisodes = 96, kFeatures = 39, kClasses = 4;
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> noise(0.0f, 1.0f);
  std::uniform_int_distribution<int> length(270, 330);
  TrainingSet set;
  set.classes = {"safe", "loc", "dis", "unb"};
  set.num_features = kFeatures;
  for (int e = 0; e < kEpisodes; ++e) {
    const int steps = length(rng);
    const int cause = e % kClasses;
    const int onset = cause == 0 ? steps
                                 : std::uniform_int_distribution<int>(
                                       steps / 3, steps - 30)(rng);
    LabelledSequence seq;
    seq.id = absl::StrCat("episode-", e);
    seq.x.resize(steps, kFeatures);
    for (int t = 0; t < steps; ++t) {
      const int y = t < onset ? 0 : cause;
      seq.y.push_back(y);
      for (int j = 0; j < kFeatures; ++j) {
        // A few features carry the label, weakly; the rest are noise.
        const float signal = (j % 8 == y) ? 0.3f : 0.0f;
        seq.x(t, j) = signal + noise(rng);
      }
    }
    set.sequences.push_back(std::move(seq));
  }
  return set;
}

// The encoded features of the data set in `dir`, or an empty set (with a
// message) if it does not read or encode.
TrainingSet FromDataset(const std::string& dir) {
  TrainingSet set;
  auto dataset = ReadDataset(dir);
  if (!dataset.ok()) {
    std::fprintf(stderr, "%s: %s\n", dir.c_str(),
                 std::string(dataset.status().message()).c_str());
    return set;
  }
  std::vector<const Episode*> episodes;
  for (const Episode& e : dataset->episodes) episodes.push_back(&e);
  auto schema = FitSchema(dataset->info, episodes);
  if (!schema.ok()) return set;
  auto encoder = FeatureEncoder::Create(*schema);
  if (!encoder.ok()) return set;
  set.classes.assign(dataset->info.classes().begin(),
                     dataset->info.classes().end());
  set.num_features = (*encoder)->size();
  for (const Episode& e : dataset->episodes) {
    auto x = EncodeEpisode(**encoder, e);
    if (!x.ok()) return TrainingSet();
    LabelledSequence seq{e.info.id(), std::move(x).value(), {}};
    for (const v1::EpisodeStep& step : e.steps) {
      seq.y.push_back(ClassIndex(dataset->info, step.label()));
    }
    set.sequences.push_back(std::move(seq));
  }
  return set;
}

struct Timing {
  double best = 1e300;
  double median = 0;
};

Timing Summarise(std::vector<double> seconds) {
  std::sort(seconds.begin(), seconds.end());
  return {seconds.front(), seconds[seconds.size() / 2]};
}

void BenchObjective(const AttributeSequences& data, int repeats, int threads) {
  CrfObjective objective(data, {.c2 = 1.0, .threads = threads});
  // A non-trivial point: a few AROW epochs' weights.
  ArowTrainer warm(data, {});
  for (int e = 0; e < 3; ++e) warm.Epoch();
  const std::vector<double>& w = warm.weights();
  std::vector<double> grad(objective.dimension());
  double f = objective.Evaluate(w.data(), grad.data());
  std::vector<double> seconds;
  for (int r = 0; r < repeats; ++r) {
    const auto start = Clock::now();
    f = objective.Evaluate(w.data(), grad.data());
    seconds.push_back(Seconds(start));
  }
  const Timing t = Summarise(seconds);
  const double steps = data.num_steps();
  std::printf(
      "objective+gradient  threads %d: best %.3f us/step (%.2f ms/pass), "
      "median %.3f us/step  [f = %.6g]\n",
      threads, t.best * 1e6 / steps, t.best * 1e3, t.median * 1e6 / steps, f);
}

void BenchArow(const AttributeSequences& data, int epochs) {
  ArowTrainer trainer(data, {});
  std::vector<double> seconds;
  int64_t errors = 0, updates = 0;
  for (int e = 0; e < epochs; ++e) {
    const auto start = Clock::now();
    const ArowEpoch& epoch = trainer.Epoch();
    seconds.push_back(Seconds(start));
    errors = epoch.errors;
    updates = epoch.updates;
  }
  const double first = seconds.front();
  const Timing t = Summarise(seconds);
  const double steps = data.num_steps();
  std::printf(
      "AROW epoch          threads 1: best %.3f us/step (%.2f ms/epoch), "
      "median %.3f, first epoch %.3f us/step  [last epoch: %lld wrong "
      "steps, %lld updates]\n",
      t.best * 1e6 / steps, t.best * 1e3, t.median * 1e6 / steps,
      first * 1e6 / steps, static_cast<long long>(errors),
      static_cast<long long>(updates));
}

double TrainAccuracy(const AttributeSequences& data,
                     const std::vector<double>& w) {
  const CrfShape shape{data.num_labels, data.num_attributes};
  Workspace ws;
  ws.Resize(data.max_length, data.num_labels);
  std::vector<int32_t> path(data.max_length);
  int64_t right = 0;
  for (int s = 0; s < data.num_sequences(); ++s) {
    const int first = data.seq_begin[s];
    const int T = data.seq_begin[s + 1] - first;
    StateScores(w.data(), data.num_labels, T, data.step_begin.data() + first,
                data.attrs.data(), ws.score.data());
    Viterbi(w.data() + shape.trans_offset(), T, data.num_labels, ws,
            path.data());
    for (int t = 0; t < T; ++t) right += path[t] == data.labels[first + t];
  }
  return static_cast<double>(right) / data.num_steps();
}

void BenchTraining(const AttributeSequences& data) {
  for (int threads : {1, 2}) {
    std::vector<TrainProgress> curve;
    LbfgsOptions options;
    options.threads = threads;
    const auto start = Clock::now();
    auto w = TrainLbfgs(data, options, {}, &curve);
    const double s = Seconds(start);
    if (!w.ok()) continue;
    std::printf(
        "crf-lbfgs training  threads %d: %.2f s, %zu iterations, training "
        "accuracy %.4f\n",
        threads, s, curve.size(), TrainAccuracy(data, *w));
  }
  const auto start = Clock::now();
  auto w = TrainArow(data, {}, {}, nullptr);
  const double s = Seconds(start);
  if (w.ok()) {
    std::printf(
        "crf-arow training   threads 1: %.2f s, 100 epochs, training "
        "accuracy %.4f\n",
        s, TrainAccuracy(data, *w));
  }
}

void Run(const char* what, const TrainingSet& set, int repeats, int epochs,
         bool train) {
  auto map = AttributeMap::Fit(set.sequences, set.num_features);
  if (!map.ok()) return;
  auto data = ExtractSequences(*map, set.sequences,
                               static_cast<int>(set.classes.size()));
  if (!data.ok()) return;
  std::printf(
      "%s: %d sequences, %d steps, %d labels, %d attributes, %.1f active "
      "attributes a step, %zu weights\n",
      what, data->num_sequences(), data->num_steps(), data->num_labels,
      data->num_attributes,
      static_cast<double>(data->attrs.size()) / data->num_steps(),
      CrfShape{data->num_labels, data->num_attributes}.size());
  for (int threads : {1, 2}) BenchObjective(*data, repeats, threads);
  BenchArow(*data, epochs);
  if (train) BenchTraining(*data);
}

// Writes `set` in CRFsuite's format to `path`; false after printing why.
bool ExportCrfsuite(const TrainingSet& set, const char* path) {
  auto map = AttributeMap::Fit(set.sequences, set.num_features);
  if (!map.ok()) {
    std::fprintf(stderr, "export: %s\n",
                 std::string(map.status().message()).c_str());
    return false;
  }
  const std::vector<std::string> names = AttributeNames(*map, {});
  std::string text;
  for (const LabelledSequence& sequence : set.sequences) {
    const absl::Status s =
        AppendCrfsuite(*map, names, set.classes, sequence, &text);
    if (!s.ok()) {
      std::fprintf(stderr, "export: %s\n", std::string(s.message()).c_str());
      return false;
    }
  }
  std::ofstream out(path, std::ios::binary);
  out << text;
  if (!out.good()) {
    std::fprintf(stderr, "export: cannot write %s\n", path);
    return false;
  }
  std::printf("wrote %zu sequences in CRFsuite's format to %s\n",
              set.sequences.size(), path);
  return true;
}

int Main(int argc, char** argv) {
  int repeats = 30, epochs = 20;
  bool train = false;
  const char* export_path = nullptr;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--repeats") && i + 1 < argc) {
      repeats = std::max(1, std::atoi(argv[++i]));
    } else if (!std::strcmp(argv[i], "--epochs") && i + 1 < argc) {
      epochs = std::max(1, std::atoi(argv[++i]));
    } else if (!std::strcmp(argv[i], "--train")) {
      train = true;
    } else if (!std::strcmp(argv[i], "--export-crfsuite") && i + 1 < argc) {
      export_path = argv[++i];
    } else {
      std::fprintf(stderr,
                   "usage: crf_objective_bench [--repeats N] [--epochs N] "
                   "[--train] [--export-crfsuite FILE]\n");
      return 2;
    }
  }
  const TrainingSet synthetic = Synthetic(1);
  if (export_path != nullptr && !ExportCrfsuite(synthetic, export_path)) {
    return 1;
  }
  Run("synthetic", synthetic, repeats, epochs, train);
  if (const char* dir = std::getenv("WENTWRONG_BENCH_DATA")) {
    const TrainingSet set = FromDataset(dir);
    if (!set.sequences.empty()) Run(dir, set, repeats, epochs, train);
  }
  return 0;
}

}  // namespace
}  // namespace wentwrong::crf

int main(int argc, char** argv) { return wentwrong::crf::Main(argc, argv); }
