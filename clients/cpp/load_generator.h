// The load generator behind `wentwrong load`: many simulated robots, each
// streaming recorded episodes to wentwrongd at a fixed observation rate (or
// their raw sensor streams in real time), on the asynchronous (callback)
// gRPC client API over a few channels.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "clients/cpp/episode_client.h"
#include "clients/cpp/load_generator_mix.h"
#include "engine/data/dataset.h"
#include "wentwrong/v1/raw.pb.h"

namespace wentwrong::client {

// The figures of one reporting interval (LoadOptions.report_every_seconds):
// latencies of the answers received in it; counters since the run started.
struct LoadInterval {
  double t_seconds = 0;   // since the first tick, at the interval's end
  double seconds = 0;     // the interval's length
  uint64_t answered = 0;  // StepResults timed in the interval
  double latency_p50_seconds = 0;
  double latency_p99_seconds = 0;
  double latency_max_seconds = 0;
  int open_streams = 0;  // robots' streams open at the interval's end
  // Since the start: as in LoadReport (streams count once they are done).
  uint64_t episodes_completed = 0;
  uint64_t request_errors = 0;
  uint64_t stream_errors = 0;
  uint64_t skipped_ticks = 0;
  uint64_t late_ticks = 0;
  uint64_t reconnects = 0;
  uint64_t reconnect_failures = 0;
  MixReport mix;
};

struct LoadOptions {
  // Robots streaming at the same time (>= 1). Default 10.
  int robots = 10;
  // Observations per second each robot sends (> 0). Default 10, the
  // paper's rate.
  double rate_hz = 10;
  // Length of the run, seconds (> 0). Default 10.
  double duration_seconds = 10;
  // gRPC channels (each its own connection) the robots are spread over,
  // round-robin (>= 1). Default 4.
  int channels = 4;
  // Start.model_set of every stream. Default empty: the server's default.
  std::string model_set;
  // Start.engines of every stream. Default empty: every engine.
  std::vector<std::string> engines;
  // Message size limit of the channels. Default 4 MiB (wentwrongd's
  // --max-message-bytes default).
  int max_message_bytes = 4 << 20;
  // Writes a robot may have waiting behind the one in flight; a tick that
  // finds the queue full is skipped and counted in LoadReport.skipped_ticks.
  // Default 8.
  int max_queued_writes = 8;
  // Closed loop (RunLoad only): each robot keeps this many observations
  // written and not yet answered, writing the next as soon as one is
  // answered, with no pacing (rate_hz is not used); the run then measures
  // the server's saturation throughput. 0: paced at rate_hz (the default).
  // At most max_queued_writes + 1.
  int in_flight = 0;
  // Threads pacing the robots (>= 1, at most robots): robot i is ticked by
  // thread i % pacing_threads, so that the generator keeps up with more
  // robots than one thread can tick. Default 2.
  int pacing_threads = 2;
  // RunRawLoad: the raw samples of each window of this many seconds go out
  // as one RawBatch (EpisodeRequestOptions.raw_batch_seconds); 0: every
  // sample its own request. Default 0.1, one request per tick.
  double raw_batch_seconds = 0.1;
  // RunRawLoad: how often per second each robot writes the requests whose
  // time has come (> 0). Default 100: a sample goes out at most 10 ms after
  // its time.
  double raw_check_hz = 100;
  // Seconds to wait for every channel to connect before the run (> 0).
  // Default 5.
  double connect_timeout_seconds = 5;
  // TLS and the bearer token of every channel (episode_client.h). Default:
  // plaintext, no token.
  ChannelSecurity security;
  // The mix of a soak. Fractions of `robots` (each 0..1, rounded to whole
  // clients; the idle and misbehaving ones are taken from the robots, at
  // least one robot must be left): idle and misbehaving clients
  // (load_generator_mix.h, MixOptions: their other options come from
  // `mix`), and reconnecting robots, which stream like the others but
  // cancel each episode's stream at a point between a quarter and three
  // quarters of its requests and open it again: with `resume`, resending
  // every request written so far with StartOptions.resume (answers already
  // received, the model version), otherwise starting the episode over. The
  // reopened episode's answers are checked complete: every observation
  // answered exactly once over the streams (with `resume`; the new stream
  // alone otherwise), the End identification, its cause that of an
  // uninterrupted stream of the same episode in this run (once one ended).
  // A resume refused because the server serves another model version now
  // (FAILED_PRECONDITION naming it) starts the episode over, counted in
  // LoadReport.resume_refused. Defaults 0, 0, 0, false.
  double idle_fraction = 0;
  double misbehave_fraction = 0;
  double reconnect_fraction = 0;
  bool resume = false;
  MixOptions mix;
  // Every this many seconds (0: never, the default) on_interval is called
  // on the thread that called RunLoad with the interval's figures.
  double report_every_seconds = 0;
  std::function<void(const LoadInterval&)> on_interval;
  // Called on the thread that called RunLoad just before the first robot
  // starts and just after the last tick (before the streams still running are
  // cancelled), with the number of streams open then. May be empty.
  std::function<void()> on_start;
  std::function<void(int open_streams)> on_end;
};

struct LoadReport {
  double elapsed_seconds = 0;      // from the first tick to the last
  uint64_t observations_sent = 0;  // observation writes started
  // Every write started but Start and End (observations, raw requests),
  // and the raw samples in them.
  uint64_t requests_sent = 0;
  uint64_t raw_samples_sent = 0;
  // StepResults received during the run, and per second of it (for the raw
  // load, the ticks the server fused and stepped).
  uint64_t observations_answered = 0;
  double observations_per_second = 0;
  // Latency from an observation's write (for the raw load, the write of the
  // raw request that closed the tick) to its StepResult, seconds.
  double latency_p50_seconds = 0;
  double latency_p99_seconds = 0;
  double latency_max_seconds = 0;
  uint64_t episodes_started = 0;
  uint64_t episodes_completed = 0;  // answered with the End Identification
  // RequestError answers, and streams that ended with a status other than
  // OK (streams the generator cancelled at the end are not counted).
  uint64_t request_errors = 0;
  uint64_t stream_errors = 0;
  // Ticks skipped because a robot's writes were queued up, and ticks the
  // pacing thread ran more than one robot period late: both mean the
  // generator (or the server behind it) did not keep up.
  uint64_t skipped_ticks = 0;
  uint64_t late_ticks = 0;
  // How late the pacing threads ran the ticks (from when each was due to
  // when it ran; to 10 %, the maximum exact); zero in closed loop.
  uint64_t ticks = 0;
  double tick_lateness_p50_seconds = 0;
  double tick_lateness_p99_seconds = 0;
  double tick_lateness_max_seconds = 0;
  int open_streams_at_end = 0;
  // The first few error messages, "seq N: message" or "stream: status",
  // and reconnection check failures, "reconnect: ...".
  std::vector<std::string> error_examples;
  // Reconnecting robots (LoadOptions.reconnect_fraction): streams cancelled
  // mid-episode and reopened; of the reopened, those that resumed, those
  // whose resume was refused for another model version (started over),
  // those whose answers were checked complete, and those that failed the
  // check (each an error).
  uint64_t reconnects = 0;
  uint64_t resumed = 0;
  uint64_t resume_refused = 0;
  uint64_t reconnects_checked = 0;
  uint64_t reconnect_failures = 0;
  // The idle and misbehaving clients.
  MixReport mix;

  // Everything that should not have happened: request and stream errors of
  // the robots, reconnection check failures, unexpected mix outcomes.
  uint64_t unexpected() const {
    return request_errors + stream_errors + reconnect_failures + mix.unexpected;
  }
};

// Runs the load against `target` (HOST:PORT): robot i streams the episodes
// episodes[(i + k) % size] for k = 0, 1, ... one stream per episode (Start,
// one observation per tick, End), its first tick i / (robots * rate_hz)
// seconds into the run, so that starts spread over the first period; it
// opens its next stream at the first tick after the previous one closed.
// In closed loop (in_flight > 0) every robot starts at once and opens its
// next stream within a millisecond of the previous one's end.
// The idle and misbehaving clients (LoadOptions.idle_fraction, ...) run
// from the first tick to the last on threads of their own and take their
// robots' places. After duration_seconds every stream still open is
// cancelled and the figures are returned. InvalidArgument naming the option out
// of range or for no episodes; Unavailable when a channel does not connect in
// time. Stream failures are counted, not returned.
[[nodiscard]] absl::StatusOr<LoadReport> RunLoad(
    const std::string& target, const std::vector<Episode>& episodes,
    const LoadOptions& options);

// The raw load: as RunLoad, but robot i streams the raw form of its
// episodes (RawEpisodeRequests of episodes[k] and raw[k], batched by
// raw_batch_seconds) paced in real time: each request is written when the
// time since its stream started reaches its robot time (a batch's: its last
// sample's), checked raw_check_hz times a second; rate_hz is not used. A
// robot whose queue is full leaves its due requests for the next check
// (counted in skipped_ticks). InvalidArgument as RunLoad, and when raw and
// episodes differ in size.
[[nodiscard]] absl::StatusOr<LoadReport> RunRawLoad(
    const std::string& target, const std::vector<Episode>& episodes,
    const std::vector<std::vector<v1::RawSample>>& raw,
    const LoadOptions& options);

}  // namespace wentwrong::client
