// What the dashboard's episode feed costs a session step: the mean time of
// Session::Handle of an observation with the metrics' observer alone, with
// the feed's observer around it and nobody watching, and with one watcher
// reading on another thread (the step turned into JSON and queued).
//
//   episode_feed_bench [--models DIR] [--name NAME] [--data DIR]
//                      [--repeats N]
//
// --models DIR   model set root (default models)
// --name NAME    model set name (default default)
// --data DIR     data set whose longest episode is replayed (default
//                data/sample)
// --repeats N    passes over the episode per case; the median pass is
//                reported (default 30)
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "engine/data/dataset.h"
#include "engine/model/loader.h"
#include "service/episode_feed.h"
#include "service/metrics.h"
#include "service/serving_models.h"
#include "service/session.h"

namespace wentwrong {
namespace {

using Clock = std::chrono::steady_clock;

[[noreturn]] void Fail(const std::string& message) {
  std::fprintf(stderr, "episode_feed_bench: %s\n", message.c_str());
  std::exit(1);
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

enum class Case { kMetrics, kFeedUnwatched, kFeedWatched };

// Median over passes of the mean time of one step.
double Bench(Case which, std::shared_ptr<const service::ServingModelSet> models,
             const Episode& episode, int repeats) {
  service::Metrics metrics;
  service::EpisodeFeed feed;
  v1::Start start;
  start.set_episode_id("bench");
  start.mutable_options()->set_identify_at_end_only(true);
  std::vector<v1::EpisodeRequest> requests;
  for (size_t i = 0; i < episode.steps.size(); ++i) {
    v1::EpisodeRequest& r = requests.emplace_back();
    r.set_seq(i + 2);
    *r.mutable_observation() = episode.steps[i].observation();
  }
  std::vector<double> passes;
  std::vector<v1::EpisodeResponse> out;
  for (int r = 0; r < repeats; ++r) {
    std::unique_ptr<service::SessionObserver> observer =
        which == Case::kMetrics
            ? metrics.NewSessionObserver()
            : feed.NewObserver(metrics.NewSessionObserver());
    absl::StatusOr<std::unique_ptr<service::Session>> session =
        service::Session::Create(start, models, service::SessionOptions{},
                                 observer.get());
    if (!session.ok()) Fail(std::string(session.status().message()));
    std::unique_ptr<service::FeedWatcher> watcher;
    std::thread reader;
    if (which == Case::kFeedWatched) {
      absl::StatusOr<std::unique_ptr<service::FeedWatcher>> w =
          feed.Watch("bench");
      if (!w.ok()) Fail(std::string(w.status().message()));
      watcher = *std::move(w);
      reader = std::thread([&watcher] {
        std::vector<service::FeedEvent> events;
        while (watcher->Next(std::chrono::milliseconds(100), &events)) {
          const bool end = !events.empty() && events.back().type == "end";
          events.clear();
          if (end) break;
        }
      });
    }
    const Clock::time_point t0 = Clock::now();
    for (const v1::EpisodeRequest& request : requests) {
      out.clear();
      (*session)->Handle(request, &out);
    }
    passes.push_back(std::chrono::duration<double>(Clock::now() - t0).count() /
                     requests.size());
    session->reset();  // closes: the watcher gets its end event
    if (reader.joinable()) reader.join();
  }
  return Median(passes);
}

}  // namespace
}  // namespace wentwrong

int main(int argc, char** argv) {
  using namespace wentwrong;
  std::string models_dir = "models", name = "default", data = "data/sample";
  int repeats = 30;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i], v = argv[i + 1];
    if (a == "--models") {
      models_dir = v;
    } else if (a == "--name") {
      name = v;
    } else if (a == "--data") {
      data = v;
    } else if (a == "--repeats") {
      repeats = std::max(1, std::atoi(v.c_str()));
    } else {
      Fail("unknown flag " + a);
    }
  }
  if (argc % 2 == 0) Fail(std::string("missing value after ") + argv[argc - 1]);
  absl::StatusOr<model::LoadedModelSet> set =
      model::LoadModelSet(models_dir, name);
  if (!set.ok()) Fail(std::string(set.status().message()));
  absl::StatusOr<std::shared_ptr<const service::ServingModelSet>> models =
      service::ServingModelSet::Create(*std::move(set));
  if (!models.ok()) Fail(std::string(models.status().message()));
  absl::StatusOr<Dataset> dataset = ReadDataset(data);
  if (!dataset.ok()) Fail(std::string(dataset.status().message()));
  if (dataset->episodes.empty()) Fail(data + ": no episodes");
  const Episode& episode =
      *std::max_element(dataset->episodes.begin(), dataset->episodes.end(),
                        [](const Episode& a, const Episode& b) {
                          return a.steps.size() < b.steps.size();
                        });
  std::printf("episode %s, %zu steps, median of %d passes per case\n",
              episode.info.id().c_str(), episode.steps.size(), repeats);
  const struct {
    Case which;
    const char* name;
  } cases[] = {{Case::kMetrics, "metrics observer only"},
               {Case::kFeedUnwatched, "feed observer, nobody watching"},
               {Case::kFeedWatched, "feed observer, one watcher"}};
  for (const auto& c : cases) {
    std::printf("  %-32s %8.3f us per step\n", c.name,
                Bench(c.which, *models, episode, repeats) * 1e6);
  }
  return 0;
}
