#include "tests/service/test_models.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <numeric>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "engine/detect/detector.h"
#include "engine/identify/registry.h"
#include "engine/model/loader.h"
#include "engine/model/model_set.h"
#include "engine/train/train.h"
#include "sim/simulator.h"

namespace wentwrong::testing {
namespace {

namespace fs = std::filesystem;

// The fixture cannot go on without its models: report and stop the process
// (a test binary whose fixture fails fails as a whole).
[[noreturn]] void Die(const std::string& what, const absl::Status& status) {
  std::fprintf(stderr, "test models: %s: %s\n", what.c_str(),
               status.ToString().c_str());
  std::abort();
}

struct Fixture {
  fs::path root;
  Dataset training;
  std::shared_ptr<const service::ServingModelSet> models;
};

Fixture* fixture = nullptr;
std::once_flag once;

void RemoveRoot() {
  if (fixture == nullptr) return;
  std::error_code ignored;
  fs::remove_all(fixture->root, ignored);
}

Dataset Simulate() {
  sim::SimulationPlan plan;
  plan.dis = 10;
  plan.loc = 7;
  plan.tower = 7;
  plan.safe_per_scenario = 2;
  plan.name = "test-models";
  sim::SimulatorOptions options;
  options.threads = 2;
  absl::StatusOr<Dataset> d = sim::SimulateDataset(plan, options, 7);
  if (!d.ok()) Die("simulate", d.status());
  return *std::move(d);
}

// Brief training: a few hundred milliseconds per engine.
ParamMap BriefParams(const std::string& engine) {
  if (engine == "lstm") return {{"hidden", "16"}, {"epochs", "15"}};
  if (engine == "crf-lbfgs") return {{"max_iterations", "40"}};
  if (engine == "crf-arow") return {{"epochs", "10"}};
  return {};
}

void Build() {
  auto* f = new Fixture;
  f->root = fs::temp_directory_path() /
            ("wentwrong_test_models_" + std::to_string(::getpid()));
  std::error_code ignored;
  fs::remove_all(f->root, ignored);
  fixture = f;
  std::atexit(RemoveRoot);
  f->training = Simulate();
  std::vector<int> all(f->training.episodes.size());
  std::iota(all.begin(), all.end(), 0);

  absl::StatusOr<model::VersionWriter> writer =
      model::VersionWriter::Begin(f->root, "default");
  if (!writer.ok()) Die("begin version", writer.status());
  for (const std::string engine : {"lstm", "hmm", "crf-lbfgs", "crf-arow"}) {
    TrainOptions options;
    options.seed = 7;
    options.threads = 2;
    options.params = BriefParams(engine);
    absl::StatusOr<TrainResult> trained =
        train::TrainEngine(f->training, all, engine, options);
    if (!trained.ok()) Die("train " + engine, trained.status());
    const absl::Status added = writer->Add(trained->bundle);
    if (!added.ok()) Die("add " + engine, added);
  }
  // The detector of SAFE behaviour, with its default options.
  detect::DetectorTrainOptions detector_options;
  detector_options.seed = 7;
  absl::StatusOr<v1::ModelBundle> detector =
      detect::TrainDetector(f->training, all, detector_options);
  if (!detector.ok()) Die("train detector", detector.status());
  const absl::Status added = writer->Add(*detector);
  if (!added.ok()) Die("add detector", added);
  const absl::Status committed = writer->Commit();
  if (!committed.ok()) Die("commit", committed);

  absl::StatusOr<model::LoadedModelSet> loaded =
      model::LoadModelSet(f->root, "default");
  if (!loaded.ok()) Die("load", loaded.status());
  absl::StatusOr<std::shared_ptr<const service::ServingModelSet>> models =
      service::ServingModelSet::Create(*std::move(loaded));
  if (!models.ok()) Die("serve", models.status());
  f->models = *std::move(models);
}

const Fixture& Get() {
  std::call_once(once, Build);
  return *fixture;
}

}  // namespace

const fs::path& TestModelRoot() { return Get().root; }

std::shared_ptr<const service::ServingModelSet> TestModels() {
  return Get().models;
}

const Dataset& TrainingEpisodes() { return Get().training; }

v1::IdentifyRequest IdentifyRequestFor(const Episode& episode) {
  v1::IdentifyRequest request;
  request.mutable_start()->set_episode_id(episode.info.id());
  for (const v1::EpisodeStep& step : episode.steps) {
    *request.add_observations() = step.observation();
  }
  return request;
}

const Dataset& SampleEpisodes() {
  static const Dataset* sample = [] {
    const char* source = std::getenv("WENTWRONG_SOURCE_DIR");
    const fs::path root = source != nullptr ? fs::path(source) : "../..";
    absl::StatusOr<Dataset> d = ReadDataset(root / "data" / "sample");
    if (!d.ok()) Die("read data/sample", d.status());
    return new Dataset(*std::move(d));
  }();
  return *sample;
}

}  // namespace wentwrong::testing
