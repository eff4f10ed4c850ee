#include "clients/cpp/episode_requests.h"

#include <cmath>
#include <utility>

namespace wentwrong::client {
namespace {

void FillStart(const Episode& episode, const EpisodeRequestOptions& options,
               v1::Start* start) {
  start->set_episode_id(options.episode_id.empty() ? episode.info.id()
                                                   : options.episode_id);
  start->set_model_set(options.model_set);
  start->set_robot_id(options.robot_id);
  start->set_site(options.site);
  for (const std::string& engine : options.engines) start->add_engines(engine);
  *start->mutable_options() = options.start_options;
}

bool SameAction(const v1::ActionState& a, const v1::ActionState& b) {
  return a.type() == b.type() && a.target() == b.target() &&
         a.support() == b.support();
}

v1::PlanEvent Event(v1::PlanEvent::Kind kind, double t,
                    const v1::ActionState* action) {
  v1::PlanEvent event;
  event.set_t(t);
  event.set_kind(kind);
  if (action != nullptr) *event.mutable_action() = *action;
  return event;
}

// The index of the batch window of time t: floor(t / window), with times a
// rounding error short of a boundary counted in the window after it (the
// simulator stamps ticks as k * 0.1).
double WindowOf(double t, double window) {
  return std::floor(t / window + 1e-9);
}

}  // namespace

std::vector<v1::PlanEvent> PlanEventsBetween(const v1::ActionState& previous,
                                             const v1::ActionState& current,
                                             double t) {
  std::vector<v1::PlanEvent> events;
  const bool was_running = previous.type() != v1::ACTION_TYPE_UNSPECIFIED;
  const bool runs = current.type() != v1::ACTION_TYPE_UNSPECIFIED;
  if (SameAction(previous, current)) {
    if (runs && previous.phase() != current.phase()) {
      events.push_back(Event(v1::PlanEvent::KIND_ACTION_PHASE, t, &current));
    }
    return events;
  }
  if (was_running) {
    events.push_back(Event(v1::PlanEvent::KIND_ACTION_END, t, nullptr));
  }
  if (runs) {
    events.push_back(Event(v1::PlanEvent::KIND_ACTION_START, t, &current));
  }
  return events;
}

std::vector<v1::EpisodeRequest> EpisodeRequests(
    const Episode& episode, const EpisodeRequestOptions& options) {
  std::vector<v1::EpisodeRequest> requests;
  requests.reserve(episode.steps.size() + 2);
  uint64_t seq = 0;
  auto next = [&]() -> v1::EpisodeRequest& {
    requests.emplace_back().set_seq(++seq);
    return requests.back();
  };

  FillStart(episode, options, next().mutable_start());

  v1::ActionState previous;  // no action before the first step
  for (const v1::EpisodeStep& step : episode.steps) {
    const v1::Observation& observation = step.observation();
    if (options.plan_events && observation.has_manipulation()) {
      const v1::ActionState& action = observation.manipulation().action();
      for (v1::PlanEvent& event :
           PlanEventsBetween(previous, action, observation.t())) {
        *next().mutable_plan() = std::move(event);
      }
      previous = action;
    }
    *next().mutable_observation() = observation;
  }
  next().mutable_end();
  return requests;
}

std::vector<v1::EpisodeRequest> RawEpisodeRequests(
    const Episode& episode, const std::vector<v1::RawSample>& raw,
    const EpisodeRequestOptions& options) {
  std::vector<v1::PlanEvent> plan;
  v1::ActionState previous;
  for (const v1::EpisodeStep& step : episode.steps) {
    const v1::Observation& observation = step.observation();
    if (!observation.has_manipulation()) continue;
    const v1::ActionState& action = observation.manipulation().action();
    for (v1::PlanEvent& event :
         PlanEventsBetween(previous, action, observation.t())) {
      plan.push_back(std::move(event));
    }
    previous = action;
  }
  std::vector<v1::EpisodeRequest> requests;
  requests.reserve(raw.size() + plan.size() + 2);
  uint64_t seq = 0;
  auto next = [&]() -> v1::EpisodeRequest& {
    requests.emplace_back().set_seq(++seq);
    return requests.back();
  };
  FillStart(episode, options, next().mutable_start());
  const double window = options.raw_batch_seconds;
  v1::RawBatch* batch = nullptr;  // the batch being filled, if any
  double batch_window = 0;
  size_t p = 0, r = 0;
  while (p < plan.size() || r < raw.size()) {
    if (p < plan.size() && (r >= raw.size() || plan[p].t() <= raw[r].t())) {
      *next().mutable_plan() = std::move(plan[p++]);
      batch = nullptr;
    } else if (window > 0) {
      const double w = WindowOf(raw[r].t(), window);
      if (batch == nullptr || w != batch_window) {
        batch = next().mutable_raw_batch();
        batch_window = w;
      }
      *batch->add_samples() = raw[r++];
    } else {
      *next().mutable_raw() = raw[r++];
    }
  }
  next().mutable_end();
  return requests;
}

std::optional<double> RequestTime(const v1::EpisodeRequest& request) {
  if (request.has_observation()) return request.observation().t();
  if (request.has_plan()) return request.plan().t();
  if (request.has_raw()) return request.raw().t();
  if (request.has_raw_batch() && request.raw_batch().samples_size() > 0) {
    const v1::RawBatch& batch = request.raw_batch();
    return batch.samples(batch.samples_size() - 1).t();
  }
  return std::nullopt;
}

std::optional<RealtimePacer::Clock::time_point> RealtimePacer::Due(
    const v1::EpisodeRequest& request) {
  const std::optional<double> t = RequestTime(request);
  if (!t.has_value()) return std::nullopt;
  if (!t0_.has_value()) {
    t0_ = *t;
    started_ = Clock::now();
  }
  return started_ + std::chrono::duration_cast<Clock::duration>(
                        std::chrono::duration<double>((*t - *t0_) / speed_));
}

}  // namespace wentwrong::client
