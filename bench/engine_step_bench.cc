// The serving cost of a model set, per step: every engine's
// EngineState::Step alone, a whole session step (service::Session::Handle
// of an observation: validate, encode, detector and every engine), and the
// identification at End of a 300-step episode (every engine labels the
// history, vote, onset, evidence).
//
//   engine_step_bench [--models DIR] [--name NAME] [--data DIR]
//                     [--steps N] [--repeats N]
//
// --models DIR   model set root (default models)
// --name NAME    model set name (default default)
// --data DIR     data set whose longest episode is replayed (default
//                data/sample); steps beyond --steps are cut off
// --steps N      episode length (default 300)
// --repeats N    passes over the episode; the median pass is reported
//                (default 50)
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "engine/data/dataset.h"
#include "engine/features/encoder.h"
#include "engine/model/loader.h"
#include "service/serving_models.h"
#include "service/session.h"

namespace wentwrong {
namespace {

using Clock = std::chrono::steady_clock;

struct Flags {
  std::string models = "models";
  std::string name = "default";
  std::string data = "data/sample";
  int steps = 300;
  int repeats = 50;
};

[[noreturn]] void Fail(const std::string& message) {
  std::fprintf(stderr, "engine_step_bench: %s\n", message.c_str());
  std::exit(1);
}

Flags ParseFlags(int argc, char** argv) {
  Flags f;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (i + 1 >= argc) Fail("missing value after " + a);
    const std::string v = argv[++i];
    if (a == "--models") {
      f.models = v;
    } else if (a == "--name") {
      f.name = v;
    } else if (a == "--data") {
      f.data = v;
    } else if (a == "--steps") {
      f.steps = std::atoi(v.c_str());
    } else if (a == "--repeats") {
      f.repeats = std::atoi(v.c_str());
    } else {
      Fail("unknown flag " + a);
    }
  }
  if (f.steps < 1 || f.repeats < 1) Fail("--steps and --repeats must be >= 1");
  return f;
}

double Seconds(Clock::duration d) {
  return std::chrono::duration<double>(d).count();
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

double Quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * v.size()))];
}

// The data set's longest episode, cut to `steps` steps.
Episode PickEpisode(const Flags& f) {
  absl::StatusOr<Dataset> dataset = ReadDataset(f.data);
  if (!dataset.ok()) Fail(std::string(dataset.status().message()));
  if (dataset->episodes.empty()) Fail(f.data + ": no episodes");
  Episode e =
      *std::max_element(dataset->episodes.begin(), dataset->episodes.end(),
                        [](const Episode& a, const Episode& b) {
                          return a.steps.size() < b.steps.size();
                        });
  if (e.steps.size() > static_cast<size_t>(f.steps)) e.steps.resize(f.steps);
  return e;
}

// Median over passes of the mean time of one Step.
void BenchEngines(const service::ServingModelSet& models,
                  const Episode& episode, int repeats) {
  absl::StatusOr<FeatureMatrix> x = EncodeEpisode(*models.encoder, episode);
  if (!x.ok()) Fail(std::string(x.status().message()));
  const int rows = static_cast<int>(x->rows());
  std::printf(
      "EngineState::Step (%d features, %d steps, median of %d "
      "passes)\n",
      static_cast<int>(x->cols()), rows, repeats);
  for (const auto& engine : models.set.engines) {
    std::vector<float> probs(engine->num_classes());
    std::vector<double> per_step;
    for (int r = 0; r < repeats; ++r) {
      std::unique_ptr<EngineState> state = engine->NewState();
      const Clock::time_point t0 = Clock::now();
      for (int t = 0; t < rows; ++t) {
        state->Step(x->row(t).data(), probs.data());
      }
      per_step.push_back(Seconds(Clock::now() - t0) / rows);
    }
    std::printf("  %-10s %8.3f us per step\n", engine->name().c_str(),
                Median(per_step) * 1e6);
  }
}

std::vector<v1::EpisodeRequest> Requests(const Episode& episode) {
  std::vector<v1::EpisodeRequest> requests;
  for (size_t i = 0; i < episode.steps.size(); ++i) {
    v1::EpisodeRequest& r = requests.emplace_back();
    r.set_seq(i + 2);
    *r.mutable_observation() = episode.steps[i].observation();
  }
  requests.emplace_back().set_seq(episode.steps.size() + 2);
  requests.back().mutable_end();
  return requests;
}

// Session::Handle of every observation (identification at End only, so
// that a step is a step) and of End.
void BenchSession(std::shared_ptr<const service::ServingModelSet> models,
                  const Episode& episode, int repeats) {
  const std::vector<v1::EpisodeRequest> requests = Requests(episode);
  v1::Start start;
  start.set_episode_id("bench");
  start.mutable_options()->set_identify_at_end_only(true);
  std::vector<double> steps, passes, ends;
  std::vector<v1::EpisodeResponse> out;
  for (int r = 0; r < repeats; ++r) {
    absl::StatusOr<std::unique_ptr<service::Session>> session =
        service::Session::Create(start, models, service::SessionOptions{});
    if (!session.ok()) Fail(std::string(session.status().message()));
    const Clock::time_point pass = Clock::now();
    for (size_t i = 0; i + 1 < requests.size(); ++i) {
      out.clear();
      const Clock::time_point t0 = Clock::now();
      (*session)->Handle(requests[i], &out);
      steps.push_back(Seconds(Clock::now() - t0));
      if (out.empty() || !out[0].has_step()) Fail("a step was refused");
    }
    passes.push_back(Seconds(Clock::now() - pass) / (requests.size() - 1));
    out.clear();
    const Clock::time_point t0 = Clock::now();
    (*session)->Handle(requests.back(), &out);
    ends.push_back(Seconds(Clock::now() - t0));
    if (out.empty() || !out.back().has_identification()) {
      Fail("End gave no identification");
    }
  }
  std::printf("Session (%d engines%s, %zu steps, %d passes)\n",
              static_cast<int>(models->set.engines.size()),
              models->detector != nullptr ? " and the detector" : "",
              requests.size() - 1, repeats);
  std::printf(
      "  step       %8.3f us median pass mean, %8.3f us p50, "
      "%8.3f us p99\n",
      Median(passes) * 1e6, Quantile(steps, 0.5) * 1e6,
      Quantile(steps, 0.99) * 1e6);
  std::printf("  End        %8.3f ms median (identification of %zu steps)\n",
              Median(ends) * 1e3, requests.size() - 1);
}

}  // namespace
}  // namespace wentwrong

int main(int argc, char** argv) {
  using namespace wentwrong;
  const Flags f = ParseFlags(argc, argv);
  absl::StatusOr<model::LoadedModelSet> set =
      model::LoadModelSet(f.models, f.name);
  if (!set.ok()) Fail(std::string(set.status().message()));
  std::printf("model set %s version %s (%s)\n", set->name.c_str(),
              set->version.c_str(), set->dir.string().c_str());
  absl::StatusOr<std::shared_ptr<const service::ServingModelSet>> models =
      service::ServingModelSet::Create(*std::move(set));
  if (!models.ok()) Fail(std::string(models.status().message()));
  const Episode episode = PickEpisode(f);
  std::printf("episode %s, %zu steps\n", episode.info.id().c_str(),
              episode.steps.size());
  BenchEngines(**models, episode, f.repeats);
  BenchSession(*models, episode, f.repeats);
  return 0;
}
