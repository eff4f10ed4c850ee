// The LSTM engine on a manipulation data set: one random 80/20 split of the
// episodes, the training time, and the step F-scores and case accuracy of
// the held-out episodes. Without --data it simulates the default data set
// (the paper's 120 episodes) in memory.
//
//   lstm_data_bench [--data DIR | --sim-seed N] [--save DIR] [--split-seed N]
//                   [--threads N] [--param key=value]...
//
// --data DIR      a data set folder (DESIGN.md's format)
// --sim-seed N    seed of the simulated default data set (default 1)
// --save DIR      also write the data set to DIR (to rerun on the same data)
// --split-seed N  seed of the split and of training (default 1)
// --threads N     training threads (default 2)
// --param k=v     an lstm hyper-parameter (hidden, epochs, lr, clip, batch,
//                 lanes, weighted), as `wentwrong train --param`
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <map>
#include <memory>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "engine/data/dataset.h"
#include "engine/features/encoder.h"
#include "engine/identify/lstm/lstm_engine.h"
#include "engine/identify/lstm/lstm_trainer.h"
#include "engine/identify/vote.h"
#include "sim/simulator.h"

namespace wentwrong::lstm {
namespace {

struct Flags {
  std::string data;
  std::string save;
  uint64_t sim_seed = 1;
  uint64_t split_seed = 1;
  int threads = 2;
  ParamMap params;
};

// CPU seconds of the whole process (every thread) so far.
double CpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

[[noreturn]] void Fail(const std::string& message) {
  std::fprintf(stderr, "lstm_data_bench: %s\n", message.c_str());
  std::exit(1);
}

Flags ParseFlags(int argc, char** argv) {
  Flags f;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (i + 1 >= argc) Fail("missing value after " + a);
    const std::string v = argv[++i];
    if (a == "--data") {
      f.data = v;
    } else if (a == "--save") {
      f.save = v;
    } else if (a == "--sim-seed") {
      f.sim_seed = std::strtoull(v.c_str(), nullptr, 10);
    } else if (a == "--split-seed") {
      f.split_seed = std::strtoull(v.c_str(), nullptr, 10);
    } else if (a == "--threads") {
      f.threads = std::atoi(v.c_str());
    } else if (a == "--param" && v.find('=') != std::string::npos) {
      f.params[v.substr(0, v.find('='))] = v.substr(v.find('=') + 1);
    } else {
      Fail("bad flag " + a + " " + v);
    }
  }
  return f;
}

Dataset LoadData(const Flags& flags) {
  absl::StatusOr<Dataset> data =
      flags.data.empty()
          ? sim::SimulateDataset(sim::SimulationPlan{}, sim::SimulatorOptions{},
                                 flags.sim_seed)
          : ReadDataset(flags.data);
  if (!data.ok()) Fail(data.status().ToString());
  if (!flags.save.empty()) {
    const absl::Status saved = WriteDataset(*data, flags.save);
    if (!saved.ok()) Fail(saved.ToString());
  }
  return *std::move(data);
}

// Encodes `which` episodes with `encoder`, labels as class indices.
std::vector<LabelledSequence> Encode(const Dataset& data,
                                     const std::vector<int>& which,
                                     const FeatureEncoder& encoder) {
  std::map<std::string, int> index;
  for (int c = 0; c < data.info.classes_size(); ++c) {
    index[data.info.classes(c)] = c;
  }
  std::vector<LabelledSequence> out;
  for (int i : which) {
    const Episode& e = data.episodes[i];
    absl::StatusOr<FeatureMatrix> x = EncodeEpisode(encoder, e);
    if (!x.ok()) Fail(x.status().ToString());
    LabelledSequence seq{e.info.id(), *std::move(x), {}};
    for (const v1::EpisodeStep& s : e.steps) seq.y.push_back(index[s.label()]);
    out.push_back(std::move(seq));
  }
  return out;
}

void Report(const Engine& engine, const std::vector<LabelledSequence>& test) {
  const int c = engine.num_classes();
  std::vector<long> confusion(static_cast<size_t>(c) * c, 0);
  int cases = 0, right = 0;
  for (const LabelledSequence& s : test) {
    absl::StatusOr<Labelling> l = engine.Label(s.x);
    if (!l.ok()) Fail(l.status().ToString());
    for (size_t t = 0; t < s.y.size(); ++t) {
      ++confusion[static_cast<size_t>(s.y[t]) * c + l->labels[t]];
    }
    const int truth = MajorityVote(s.y, c).cause;
    if (truth == kSafeClass) continue;
    ++cases;
    right += MajorityVote(l->labels, c).cause == truth;
  }
  std::printf("test   steps: ");
  for (int k = 0; k < c; ++k) {
    std::vector<long> one(4, 0);  // this class against the rest
    for (int g = 0; g < c; ++g) {
      for (int p = 0; p < c; ++p) {
        one[(g == k) * 2 + (p == k)] +=
            confusion[static_cast<size_t>(g) * c + p];
      }
    }
    const double f1 =
        2.0 * one[3] / std::max<long>(1, 2 * one[3] + one[1] + one[2]);
    std::printf("%s F1 %.3f  ", engine.classes()[k].c_str(), f1);
  }
  std::printf("macro F1 %.3f\n", MacroF1(confusion, c));
  std::printf("test   anomalous cases right after the vote: %d / %d\n", right,
              cases);
}

}  // namespace
}  // namespace wentwrong::lstm

int main(int argc, char** argv) {
  using namespace wentwrong;
  using namespace wentwrong::lstm;
  const Flags flags = ParseFlags(argc, argv);
  const Dataset data = LoadData(flags);
  const int n = static_cast<int>(data.episodes.size());
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::mt19937_64 rng(flags.split_seed);
  std::shuffle(order.begin(), order.end(), rng);
  const int n_train = static_cast<int>(0.8 * n + 0.5);
  const std::vector<int> train_ids(order.begin(), order.begin() + n_train);
  const std::vector<int> test_ids(order.begin() + n_train, order.end());

  std::vector<const Episode*> train_episodes;
  for (int i : train_ids) train_episodes.push_back(&data.episodes[i]);
  absl::StatusOr<v1::FeatureSchema> schema =
      FitSchema(data.info, train_episodes);
  if (!schema.ok()) Fail(schema.status().ToString());
  absl::StatusOr<std::unique_ptr<FeatureEncoder>> encoder =
      FeatureEncoder::Create(*schema);
  if (!encoder.ok()) Fail(encoder.status().ToString());

  TrainingSet set;
  set.classes.assign(data.info.classes().begin(), data.info.classes().end());
  set.num_features = (*encoder)->size();
  set.sequences = Encode(data, train_ids, **encoder);
  const std::vector<LabelledSequence> test = Encode(data, test_ids, **encoder);
  long steps = 0;
  for (const LabelledSequence& s : set.sequences) steps += s.y.size();
  std::printf(
      "data   %d episodes: %d train (%ld steps), %d test; %d features\n", n,
      n_train, steps, n - n_train, set.num_features);

  TrainOptions options;
  options.seed = flags.split_seed;
  options.threads = flags.threads;
  options.params = flags.params;
  const auto start = std::chrono::steady_clock::now();
  const double cpu_start = CpuSeconds();
  absl::StatusOr<TrainResult> result = Kind().train(set, options);
  const double cpu = CpuSeconds() - cpu_start;
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  if (!result.ok()) Fail(result.status().ToString());
  const TrainProgress& last = result->curve.back();
  std::printf(
      "train  %d epochs in %.1f s wall (%.2f us/step), %.1f s cpu  loss %.4f  "
      "F1 %.3f\n",
      last.epoch, seconds, seconds / last.epoch / steps * 1e6, cpu, last.loss,
      last.f1);
  absl::StatusOr<std::unique_ptr<Engine>> engine = Kind().load(result->bundle);
  if (!engine.ok()) Fail(engine.status().ToString());
  Report(**engine, test);
  return 0;
}
