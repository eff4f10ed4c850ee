#include "tests/service/test_models.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <numeric>
#include <optional>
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
  std::shared_ptr<const service::ServingModelSet> models;
};

Fixture* fixture = nullptr;
std::once_flag once;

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

// Trains the engines and the detector on `training` and writes them as a
// version of root/default.
void Train(const Dataset& training, const fs::path& root) {
  std::vector<int> all(training.episodes.size());
  std::iota(all.begin(), all.end(), 0);
  absl::StatusOr<model::VersionWriter> writer =
      model::VersionWriter::Begin(root, "default");
  if (!writer.ok()) Die("begin version", writer.status());
  for (const std::string engine : {"lstm", "hmm", "crf-lbfgs", "crf-arow"}) {
    TrainOptions options;
    options.seed = 7;
    options.threads = 2;
    options.params = BriefParams(engine);
    absl::StatusOr<TrainResult> trained =
        train::TrainEngine(training, all, engine, options);
    if (!trained.ok()) Die("train " + engine, trained.status());
    const absl::Status added = writer->Add(trained->bundle);
    if (!added.ok()) Die("add " + engine, added);
  }
  // The detector of SAFE behaviour, with its default options.
  detect::DetectorTrainOptions detector_options;
  detector_options.seed = 7;
  absl::StatusOr<v1::ModelBundle> detector =
      detect::TrainDetector(training, all, detector_options);
  if (!detector.ok()) Die("train detector", detector.status());
  const absl::Status added = writer->Add(*detector);
  if (!added.ok()) Die("add detector", added);
  const absl::Status committed = writer->Commit();
  if (!committed.ok()) Die("commit", committed);
}

// The newest modification time of the static libraries under `dirs`
// (recursively), as file_clock counts (which may be negative: libstdc++'s
// epoch is in 2174); none when there is no library there.
std::optional<int64_t> NewestLibraryTime(const std::vector<fs::path>& dirs) {
  std::optional<int64_t> newest;
  for (const fs::path& dir : dirs) {
    std::error_code ec;
    for (fs::recursive_directory_iterator it(dir, ec), end; !ec && it != end;
         it.increment(ec)) {
      if (it->path().extension() != ".a") continue;
      const auto time = fs::last_write_time(it->path(), ec);
      if (ec) break;
      const int64_t count = time.time_since_epoch().count();
      newest = newest.has_value() ? std::max(*newest, count) : count;
    }
  }
  return newest;
}

// The folder the test models of this build live in, shared by every test
// program of the build (ctest runs each test in a process of its own) and
// trained once, by the first process that needs them. Keyed by the build
// folder (this program's <build>/tests/..) and the newest of the libraries
// the models come from (<build>/engine/, <build>/sim/ and this file's
// own in <build>/tests/service/), so that a rebuild of any of them trains
// afresh. A program elsewhere keys them by its own path, size and time.
fs::path CacheRoot() {
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  const fs::path build = exe.parent_path().parent_path();
  const std::optional<int64_t> libraries = NewestLibraryTime(
      {build / "engine", build / "sim", build / "tests" / "service"});
  const std::string key =
      libraries.has_value()
          ? build.string() + ":" + std::to_string(*libraries)
          : exe.string() + ":" + std::to_string(fs::file_size(exe, ec)) + ":" +
                std::to_string(
                    fs::last_write_time(exe, ec).time_since_epoch().count());
  uint64_t hash = 14695981039346656037ull;  // FNV-1a
  for (unsigned char c : key) hash = (hash ^ c) * 1099511628211ull;
  char hex[17];
  std::snprintf(hex, sizeof(hex), "%016llx",
                static_cast<unsigned long long>(hash));
  return fs::temp_directory_path() /
         (std::string("wentwrong_test_models_") + hex);
}

// The cached model set, trained under an exclusive lock by the first
// process that needs it: written beside the cache and renamed into place,
// so that a reader never sees half of it.
std::shared_ptr<const service::ServingModelSet> LoadOrTrain(
    const fs::path& root) {
  const std::string lock_path = root.string() + ".lock";
  const int lock = ::open(lock_path.c_str(), O_CREAT | O_RDWR, 0644);
  if (lock >= 0) ::flock(lock, LOCK_EX);
  absl::StatusOr<model::LoadedModelSet> loaded =
      model::LoadModelSet(root, "default");
  if (!loaded.ok()) {
    std::error_code ignored;
    fs::remove_all(root, ignored);
    const fs::path building =
        root.string() + ".building." + std::to_string(::getpid());
    fs::remove_all(building, ignored);
    Train(TrainingEpisodes(), building);
    fs::rename(building, root, ignored);
    if (ignored) Die("rename " + building.string(), absl::InternalError(""));
    loaded = model::LoadModelSet(root, "default");
  }
  if (lock >= 0) {
    ::flock(lock, LOCK_UN);
    ::close(lock);
  }
  if (!loaded.ok()) Die("load", loaded.status());
  absl::StatusOr<std::shared_ptr<const service::ServingModelSet>> models =
      service::ServingModelSet::Create(*std::move(loaded));
  if (!models.ok()) Die("serve", models.status());
  return *std::move(models);
}

void Build() {
  auto* f = new Fixture;
  f->root = CacheRoot();
  f->models = LoadOrTrain(f->root);
  fixture = f;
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

const Dataset& TrainingEpisodes() {
  static const Dataset* training = new Dataset(Simulate());
  return *training;
}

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
