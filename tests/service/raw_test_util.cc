#include "tests/service/raw_test_util.h"

#include <cstdio>
#include <cstdlib>
#include <map>
#include <mutex>
#include <string>

#include "clients/cpp/episode_requests.h"
#include "sim/raw_streams.h"
#include "sim/simulator.h"

namespace wentwrong::testing {

const std::vector<RawEpisode>& RawEpisodes() {
  static const std::vector<RawEpisode>* const episodes = [] {
    sim::SimulationPlan plan;
    plan.dis = 1;
    plan.loc = 1;
    plan.tower = 1;
    plan.unb_fraction = 1;
    plan.name = "raw-test";
    std::mutex mu;
    std::map<std::string, std::vector<v1::RawSample>> raw;
    absl::StatusOr<Dataset> data = sim::SimulateDataset(
        plan, sim::SimulatorOptions(), 11,
        [&](const sim::SimulatedEpisode& e) -> absl::Status {
          std::vector<v1::RawSample> samples =
              sim::MakeRawStreams(e.raw_truth, sim::RawStreamOptions(), e.seed);
          std::lock_guard<std::mutex> lock(mu);
          raw[e.episode.info.id()] = std::move(samples);
          return absl::OkStatus();
        });
    if (!data.ok()) {
      std::fprintf(stderr, "raw episodes: %s\n",
                   data.status().ToString().c_str());
      std::abort();
    }
    auto* out = new std::vector<RawEpisode>;
    for (Episode& e : data->episodes) {
      const std::string id = e.info.id();
      out->push_back({std::move(e), std::move(raw[id])});
    }
    return out;
  }();
  return *episodes;
}

std::vector<v1::EpisodeRequest> RawStream(const RawEpisode& e) {
  return client::RawEpisodeRequests(e.episode, e.raw);
}

}  // namespace wentwrong::testing
