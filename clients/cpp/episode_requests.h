// The request stream of a recorded episode: what a robot would have sent
// wentwrongd while it ran the episode (service.proto, StreamEpisode).
#pragma once

#include <chrono>
#include <optional>
#include <string>
#include <vector>

#include "engine/data/dataset.h"
#include "wentwrong/v1/raw.pb.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::client {

struct EpisodeRequestOptions {
  // Start.episode_id. Default empty: the episode's own id (EpisodeInfo.id).
  std::string episode_id;
  // Start.model_set. Default empty: the server's default model set.
  std::string model_set;
  // Start.robot_id and Start.site, for the server's episode history.
  // Default empty: none.
  std::string robot_id;
  std::string site;
  // Start.engines. Default empty: every engine of the model set.
  std::vector<std::string> engines;
  // Start.options. Default: identify at the first detection and at End,
  // no per-step labels, the robot's own flag honoured.
  v1::StartOptions start_options;
  // Derive plan events from the recorded actions. Default false. When true,
  // before every manipulation observation whose action differs from the
  // previous step's, the stream holds (at that observation's t) an
  // ACTION_END when an action was running and another starts or none runs,
  // an ACTION_START carrying the new action when one starts (type, target
  // or support changed), or an ACTION_PHASE when only the phase changed.
  bool plan_events = false;
  // RawEpisodeRequests: when > 0, the raw samples of each window of this
  // many seconds of robot time (window k holds the samples with
  // k * w <= t < (k + 1) * w) go out as one RawBatch request, as long as no
  // plan event stands between them; kRawBatchSeconds (0.1) makes one
  // request per 10 Hz tick. Default 0: every sample its own raw request.
  double raw_batch_seconds = 0;
};

// The batch window `wentwrong replay --raw` and `wentwrong load --raw` use
// unless told otherwise: one RawBatch per 10 Hz observation tick.
inline constexpr double kRawBatchSeconds = 0.1;

// The requests of `episode` in stream order: Start (seq 1) with the
// options above, then one Observation per step in the episode's order
// (with the derived plan events before it when asked for), seq 2, 3, ...
// without gaps, then End (the last seq). An episode without steps gives
// Start and End only. Never fails: the episode is sent as it is recorded,
// and the server judges it.
std::vector<v1::EpisodeRequest> EpisodeRequests(
    const Episode& episode, const EpisodeRequestOptions& options = {});

// The raw form of `episode`: what a robot that does not fuse its sensors
// would have sent. Start (seq 1) with the options above, then the raw
// samples `raw` (raw/<id>.rawpb, ReadRawStream) and the plan events derived
// from the recorded actions (PlanEventsBetween, at each observation's t,
// whatever options.plan_events says) merged by time, a plan event before a
// raw sample at the same time, each list in its own order; then End. The
// raw samples go out in RawBatch requests of options.raw_batch_seconds
// windows (a plan event closes the batch before it), or one per request
// when that is 0. The fused observations are not sent. Never fails.
std::vector<v1::EpisodeRequest> RawEpisodeRequests(
    const Episode& episode, const std::vector<v1::RawSample>& raw,
    const EpisodeRequestOptions& options = {});

// The plan events that stand between two consecutive recorded actions
// (`previous` at the step before, `current` at time t), in the order
// EpisodeRequests puts them. None when the actions are equal.
std::vector<v1::PlanEvent> PlanEventsBetween(const v1::ActionState& previous,
                                             const v1::ActionState& current,
                                             double t);

// The recorded time of a request, by which a paced stream writes it: an
// observation's, a plan event's or a raw sample's t, a raw batch's last
// sample's (it can go once that sample exists); none for Start, End and an
// empty batch.
std::optional<double> RequestTime(const v1::EpisodeRequest& request);

// When each request of a stream paced by its recorded times is due: the
// first timed request when it is asked about, each later one (t - t0) /
// speed after it (t0 the first's time). Not thread-safe: one per stream.
class RealtimePacer {
 public:
  using Clock = std::chrono::steady_clock;
  // `speed` > 0 (2: twice as fast).
  explicit RealtimePacer(double speed) : speed_(speed) {}
  // The time `request` is due, or nullopt when it has no recorded time.
  std::optional<Clock::time_point> Due(const v1::EpisodeRequest& request);

 private:
  const double speed_;
  std::optional<double> t0_;
  Clock::time_point started_;
};

}  // namespace wentwrong::client
