// The cost of the raw path per second of robot time: a simulated episode's
// raw streams (16 kHz mono audio in 64 ms chunks, gripper 50 Hz, laser
// 40 Hz, camera 10 Hz; sim/raw_streams.h) through RawFusion alone, and
// through a whole service::Session (fusion, then per tick validation,
// encoding, the detector and every engine, and the identification at End),
// with a trained sound classifier. CPU seconds per robot second give the
// robots one core keeps up with.
//
//   raw_path_bench [--models DIR] [--name NAME] [--repeats N]
//                  [--train-scenes N]
//
// --models DIR       model set root (default models)
// --name NAME        model set name (default default)
// --repeats N        passes over the episode; the median is reported
//                    (default 9)
// --train-scenes N   synthesised scenes the sound classifier is trained on
//                    when the model set has none (default 40, seed 1)
#include <time.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "clients/cpp/episode_requests.h"
#include "engine/fusion/raw_fusion.h"
#include "engine/model/loader.h"
#include "service/serving_models.h"
#include "service/session.h"
#include "sim/raw_streams.h"
#include "sim/simulator.h"
#include "sim/sound_scenes.h"

namespace wentwrong {
namespace {

double CpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) +
         1e-9 * static_cast<double>(ts.tv_nsec);
}

struct Flags {
  std::string models = "models";
  std::string name = "default";
  int repeats = 9;
  int train_scenes = 40;
};

[[noreturn]] void Fail(const std::string& message) {
  std::fprintf(stderr, "raw_path_bench: %s\n", message.c_str());
  std::exit(1);
}

Flags ParseFlags(int argc, char** argv) {
  Flags f;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (i + 1 >= argc) Fail("flag " + arg + " needs a value");
    const std::string value = argv[++i];
    if (arg == "--models") {
      f.models = value;
    } else if (arg == "--name") {
      f.name = value;
    } else if (arg == "--repeats") {
      f.repeats = std::atoi(value.c_str());
    } else if (arg == "--train-scenes") {
      f.train_scenes = std::atoi(value.c_str());
    } else {
      Fail("unknown flag " + arg);
    }
  }
  if (f.repeats < 1) Fail("--repeats must be >= 1");
  if (f.train_scenes < 2) Fail("--train-scenes must be >= 2");
  return f;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// One tower episode (the longest scenario) with its raw streams.
struct Input {
  Episode episode;
  std::vector<v1::RawSample> raw;
};

Input Simulate() {
  sim::SimulationPlan plan;
  plan.dis = 0;
  plan.loc = 0;
  plan.tower = 1;
  plan.unb_fraction = 1;
  Input input;
  absl::StatusOr<Dataset> data =
      sim::SimulateDataset(plan, sim::SimulatorOptions(), 1,
                           [&](const sim::SimulatedEpisode& e) -> absl::Status {
                             input.raw = sim::MakeRawStreams(
                                 e.raw_truth, sim::RawStreamOptions(), e.seed);
                             return absl::OkStatus();
                           });
  if (!data.ok() || data->episodes.size() != 1) {
    Fail("simulate: " + std::string(data.status().message()));
  }
  input.episode = std::move(data->episodes[0]);
  return input;
}

int Run(const Flags& f) {
  absl::StatusOr<model::LoadedModelSet> loaded =
      model::LoadModelSet(f.models, f.name);
  if (!loaded.ok()) Fail(std::string(loaded.status().message()));
  absl::StatusOr<std::shared_ptr<const service::ServingModelSet>> served =
      service::ServingModelSet::Create(*std::move(loaded));
  if (!served.ok()) Fail(std::string(served.status().message()));
  std::shared_ptr<const service::ServingModelSet> models = *served;
  std::string sound_from = "the model set's sound.pb";
  if (models->sound == nullptr) {
    // Train one as sound_bench does, and serve the set with it.
    sim::SoundSceneOptions scenes;
    scenes.scenes = f.train_scenes;
    const fusion::SoundOptions options;
    auto classifier = fusion::SoundClassifier::Train(
        sim::SoundExamples(sim::MakeSoundWindows(scenes, options, 1), 0.0,
                           false),
        options, {});
    if (!classifier.ok()) Fail(std::string(classifier.status().message()));
    model::LoadedModelSet set = models->set;
    set.sound_bundle = (*classifier)->ToBundle();
    served = service::ServingModelSet::Create(std::move(set));
    if (!served.ok()) Fail(std::string(served.status().message()));
    models = *served;
    sound_from = "an SVM trained on " + std::to_string(f.train_scenes) +
                 " synthesised scenes";
  }

  const Input input = Simulate();
  const double robot_seconds =
      input.raw.back().t() - input.raw.front().t() + 0.1;
  std::map<int, size_t> per_sensor;
  size_t audio_bytes = 0;
  for (const v1::RawSample& s : input.raw) {
    ++per_sensor[s.kind_case()];
    if (s.has_audio()) audio_bytes += s.audio().pcm16().size();
  }
  const std::vector<v1::EpisodeRequest> requests =
      client::RawEpisodeRequests(input.episode, input.raw);

  std::vector<double> fusion_cpu, session_cpu, stream_cpu;
  size_t ticks = 0, steps = 0;
  for (int r = 0; r < f.repeats; ++r) {
    {
      const double start = CpuSeconds();
      fusion::RawFusion fusion(fusion::RawFusionOptions(), models->sound.get());
      std::vector<v1::Observation> out;
      for (const v1::RawSample& s : input.raw) {
        if (fusion.Add(s, &out)) Fail("a simulated sample was refused");
      }
      fusion.Flush(&out);
      fusion_cpu.push_back(CpuSeconds() - start);
      ticks = out.size();
    }
    {
      const double start = CpuSeconds();
      absl::StatusOr<std::unique_ptr<service::Session>> session =
          service::Session::Create(requests[0].start(), models,
                                   service::SessionOptions());
      if (!session.ok()) Fail(std::string(session.status().message()));
      std::vector<v1::EpisodeResponse> answers;
      size_t stepped = 0;
      double before_end = 0;
      for (size_t i = 1; i < requests.size(); ++i) {
        if (requests[i].has_end()) before_end = CpuSeconds();
        answers.clear();
        (*session)->Handle(requests[i], &answers);
        for (const v1::EpisodeResponse& a : answers) {
          if (a.has_error()) Fail("refused: " + a.error().message());
          stepped += a.has_step();
        }
      }
      const double end = CpuSeconds();
      stream_cpu.push_back(before_end - start);
      session_cpu.push_back(end - start);
      steps = stepped;
    }
  }
  const double fusion_per_s = Median(fusion_cpu) / robot_seconds;
  const double stream_per_s = Median(stream_cpu) / robot_seconds;
  const double session_per_s = Median(session_cpu) / robot_seconds;
  std::printf("raw path: model set %s/%s, %zu engines; sound: %s\n",
              models->set.name.c_str(), models->set.version.c_str(),
              models->set.engines.size(), sound_from.c_str());
  std::printf(
      "episode: %s, %.1f s of robot time: %zu audio chunks (%zu bytes, 16 kHz "
      "mono), %zu gripper, %zu laser, %zu camera frames; %zu ticks, %zu "
      "steps\n",
      input.episode.info.id().c_str(), robot_seconds,
      per_sensor[v1::RawSample::kAudio], audio_bytes,
      per_sensor[v1::RawSample::kGripper], per_sensor[v1::RawSample::kLaser],
      per_sensor[v1::RawSample::kObjects], ticks, steps);
  std::printf("median of %d passes, CPU per second of robot time:\n",
              f.repeats);
  std::printf(
      "  fusion alone (RawFusion)          %8.3f ms  -> %6.0f robots "
      "per core\n",
      1e3 * fusion_per_s, 1.0 / fusion_per_s);
  std::printf(
      "  session, fusion and steps        %8.3f ms  -> %6.0f robots "
      "per core\n",
      1e3 * stream_per_s, 1.0 / stream_per_s);
  std::printf(
      "  session, with End's identification %6.3f ms  -> %6.0f robots "
      "per core\n",
      1e3 * session_per_s, 1.0 / session_per_s);
  return 0;
}

}  // namespace
}  // namespace wentwrong

int main(int argc, char** argv) {
  return wentwrong::Run(wentwrong::ParseFlags(argc, argv));
}
