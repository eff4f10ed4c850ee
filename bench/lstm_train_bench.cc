// Training and inference speed of the LSTM engine on data of the size of the
// default data set: 96 episodes of ~300 steps, 40 features, 4 classes,
// hidden 64. Prints seconds per epoch and the projected 500-epoch time for
// 1 and 2 threads, the training F-score reached, and the cost per step of
// Step() and Label().
//
//   lstm_train_bench [--epochs N] [--full] [--batch B] [--lanes L]
//
// --epochs N   epochs timed per thread count (default 10)
// --full       also trains the full 500 epochs on 2 threads and reports the
//              time and final training F-score
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <random>
#include <string>
#include <vector>

#include "engine/identify/lstm/lstm_engine.h"
#include "engine/identify/lstm/lstm_trainer.h"

namespace wentwrong::lstm {
namespace {

constexpr int kEpisodes = 96;
constexpr int kFeatures = 40;
constexpr int kClasses = 4;

// Episodes with a learnable structure that needs memory. Every episode has
// short cue pulses (three steps in feature 1, 2 or 3) at random times; an
// anomaly starts with a pulse and raises a shared anomaly feature (10) from
// then on, and its class is the feature of that last pulse. Safe until the
// onset; a quarter of the episodes stay safe. All under Gaussian noise, with
// a phase-like nuisance signal.
TrainingSet MakeData(int episodes, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> noise(0.0f, 0.3f);
  std::uniform_int_distribution<int> length(270, 330);
  std::uniform_int_distribution<int> cue_of(1, kClasses - 1);
  TrainingSet data;
  data.classes = {"safe", "a", "b", "c"};
  data.num_features = kFeatures;
  for (int e = 0; e < episodes; ++e) {
    const int steps = length(rng);
    const int cause = e % kClasses;  // 0: a safe episode
    const int onset = cause == 0 ? steps
                                 : std::uniform_int_distribution<int>(
                                       steps / 3, steps - 30)(rng);
    LabelledSequence seq;
    seq.id = "episode-" + std::to_string(e);
    seq.x.resize(steps, kFeatures);
    seq.y.resize(steps);
    int pulse = 0, pulse_left = 0;
    for (int t = 0; t < steps; ++t) {
      for (int k = 0; k < kFeatures; ++k) seq.x(t, k) = noise(rng);
      seq.x(t, 20) += std::sin(0.05f * t);
      if (t == onset) {
        pulse = cause;
        pulse_left = 3;
      } else if (t < onset && pulse_left == 0 && rng() % 40 == 0) {
        pulse = cue_of(rng);  // a distractor before the onset
        pulse_left = 3;
      }
      if (pulse_left > 0) {
        seq.x(t, pulse) += 1.5f;
        --pulse_left;
      }
      const bool anomalous = t >= onset;
      if (anomalous) seq.x(t, 10) += 1.0f;
      seq.y[t] = anomalous ? cause : 0;
    }
    data.sequences.push_back(std::move(seq));
  }
  return data;
}

// CPU seconds of the whole process (every thread) so far.
double CpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since)
      .count();
}

struct Flags {
  int epochs = 10;
  bool full = false;
  int batch = LstmTrainOptions().batch;
  int lanes = LstmTrainOptions().lanes;
};

Flags ParseFlags(int argc, char** argv) {
  Flags f;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() { return i + 1 < argc ? std::atoi(argv[++i]) : 0; };
    if (a == "--epochs") {
      f.epochs = next();
    } else if (a == "--full") {
      f.full = true;
    } else if (a == "--batch") {
      f.batch = next();
    } else if (a == "--lanes") {
      f.lanes = next();
    } else {
      std::fprintf(stderr, "unknown flag %s\n", a.c_str());
      std::exit(2);
    }
  }
  if (f.epochs < 1) f.epochs = 1;
  return f;
}

// The engine of `trained`, through a bundle as the service would load it.
std::unique_ptr<Engine> MakeEngine(const TrainingSet& data,
                                   const TrainedLstm& trained) {
  v1::ModelBundle bundle;
  bundle.set_engine("lstm");
  for (const std::string& c : data.classes) bundle.add_classes(c);
  StoreParams(trained.params, &bundle);
  absl::StatusOr<std::unique_ptr<Engine>> engine = LoadLstm(bundle);
  if (!engine.ok()) {
    std::fprintf(stderr, "%s\n", engine.status().ToString().c_str());
    std::exit(1);
  }
  return *std::move(engine);
}

// Macro F-score of the steps of `test` labelled by `engine`.
double HeldOutF1(const Engine& engine, const TrainingSet& test) {
  std::vector<long> confusion(kClasses * kClasses, 0);
  for (const LabelledSequence& s : test.sequences) {
    absl::StatusOr<Labelling> l = engine.Label(s.x);
    if (!l.ok()) continue;
    for (size_t t = 0; t < s.y.size(); ++t) {
      ++confusion[s.y[t] * kClasses + l->labels[t]];
    }
  }
  return MacroF1(confusion, kClasses);
}

// Trains `epochs` epochs and prints the timing line; returns the model.
TrainedLstm TimeTraining(const TrainingSet& data, const TrainingSet& test,
                         const Flags& flags, int threads, int epochs) {
  LstmTrainOptions o;
  o.epochs = epochs;
  o.threads = threads;
  o.batch = flags.batch;
  o.lanes = flags.lanes;
  const auto start = std::chrono::steady_clock::now();
  const double cpu_start = CpuSeconds();
  absl::StatusOr<TrainedLstm> trained = TrainLstm(data, o);
  const double seconds = Seconds(start);
  const double cpu = CpuSeconds() - cpu_start;
  if (!trained.ok()) {
    std::fprintf(stderr, "%s\n", trained.status().ToString().c_str());
    std::exit(1);
  }
  long steps = 0;
  for (const LabelledSequence& s : data.sequences) steps += s.y.size();
  const double per_epoch = seconds / epochs;
  std::printf(
      "train  threads=%d  epochs=%d  wall %.4f s/epoch (%.3f us/step, "
      "500 epochs: %.1f s)  cpu %.4f s/epoch  loss %.4f  train F1 %.3f  "
      "held-out F1 %.3f\n",
      threads, epochs, per_epoch, per_epoch / steps * 1e6, per_epoch * 500,
      cpu / epochs, trained->curve.back().loss, trained->curve.back().f1,
      HeldOutF1(*MakeEngine(data, *trained), test));
  return *std::move(trained);
}

// Times Step() over every episode and Label() of every episode.
void TimeInference(const TrainingSet& data, const TrainedLstm& trained) {
  const std::unique_ptr<Engine> engine = MakeEngine(data, trained);
  long steps = 0;
  for (const LabelledSequence& s : data.sequences) steps += s.x.rows();
  std::vector<float> probs(kClasses);
  double sink = 0;
  for (int pass = 0; pass < 2; ++pass) {  // the first pass warms up
    auto start = std::chrono::steady_clock::now();
    double cpu = CpuSeconds();
    for (const LabelledSequence& s : data.sequences) {
      std::unique_ptr<EngineState> state = engine->NewState();
      for (int t = 0; t < s.x.rows(); ++t) {
        state->Step(s.x.row(t).data(), probs.data());
        sink += probs[1];
      }
    }
    const double step_us = Seconds(start) / steps * 1e6;
    const double step_cpu_us = (CpuSeconds() - cpu) / steps * 1e6;
    start = std::chrono::steady_clock::now();
    cpu = CpuSeconds();
    for (const LabelledSequence& s : data.sequences) {
      absl::StatusOr<Labelling> l = engine->Label(s.x);
      if (l.ok()) sink += l->posteriors(0, 1);
    }
    const double label_us = Seconds(start) / steps * 1e6;
    const double label_cpu_us = (CpuSeconds() - cpu) / steps * 1e6;
    if (pass == 0) continue;
    std::printf(
        "infer  Step() wall %.3f us/step (cpu %.3f)  Label() wall %.3f "
        "us/step (cpu %.3f)%s\n",
        step_us, step_cpu_us, label_us, label_cpu_us, sink > 0 ? "" : " ");
  }
}

}  // namespace
}  // namespace wentwrong::lstm

int main(int argc, char** argv) {
  using namespace wentwrong::lstm;
  const Flags flags = ParseFlags(argc, argv);
  const wentwrong::TrainingSet data = MakeData(kEpisodes, 7);
  const wentwrong::TrainingSet test = MakeData(kEpisodes / 4, 8);
  long steps = 0;
  for (const auto& s : data.sequences) steps += s.y.size();
  std::printf(
      "data   %d episodes, %ld steps, %d features, %d classes; hidden %d, "
      "batch %d, lanes %d\n",
      kEpisodes, steps, kFeatures, kClasses, LstmTrainOptions().hidden,
      flags.batch, flags.lanes);
  TimeTraining(data, test, flags, 1, flags.epochs);
  TrainedLstm trained = TimeTraining(data, test, flags, 2, flags.epochs);
  if (flags.full) trained = TimeTraining(data, test, flags, 2, 500);
  TimeInference(data, trained);
  return 0;
}
