// The server's Prometheus metrics (prometheus-cpp core), served on /metrics.
// Names follow wentwrong_<what>_<unit>; labels are bounded (engine, cause,
// trigger, source, code, outcome, sensor; model set, version and engine of
// the sets served), never episode ids.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "prometheus/counter.h"
#include "prometheus/family.h"
#include "prometheus/gauge.h"
#include "prometheus/histogram.h"
#include "prometheus/registry.h"
#include "service/session.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::service {

// How a stream or a whole-episode call ended, for
// wentwrong_episodes_total{outcome}.
enum class EpisodeOutcome {
  kIdentified,  // answered its final identification
  kError,       // ended with a status other than OK (not idle, not cancel)
  kCancelled,   // the client went away or the server shut down
  kIdle,        // no request for --idle-timeout
};

// Thread-safe: every method may run on any thread.
class Metrics {
 public:
  Metrics();
  Metrics(const Metrics&) = delete;
  Metrics& operator=(const Metrics&) = delete;

  // An observer for one session; it looks up its label children on the
  // session's first step and identification, so a step costs two
  // histogram observations and one counter increment. It must outlive the
  // session and serve one session at a time.
  std::unique_ptr<SessionObserver> NewSessionObserver();

  void SessionOpened();  // wentwrong_active_sessions + 1
  void SessionClosed();  // wentwrong_active_sessions - 1
  void EpisodeEnded(EpisodeOutcome outcome);
  // A stream ended with the non-OK gRPC `code`.
  void StreamError(int code);
  // A stream started with Start.options.resume (wentwrong_streams_resumed_
  // total), and answers such a stream made but did not send because the
  // client had them (wentwrong_resume_answers_suppressed_total).
  void StreamResumed();
  void AnswersSuppressed(uint64_t n);
  // A limit per connection or per token refused a stream, a message or an
  // Identify call (wentwrong_limit_refusals_total{limit}; `limit` is
  // security::LimitName's).
  void LimitRefused(const std::string& limit);
  // A reload finished (ok) or failed.
  void ModelReload(bool ok);
  // A model set version's outcome the first time a reload met it
  // (wentwrong_model_versions_total{outcome}): "loaded" (swapped in) or
  // "broken" (damaged: it does not load, and is passed over).
  void ModelVersion(const std::string& outcome);
  // A request whose bytes do not parse as the method's message
  // (wentwrong_malformed_messages_total{method}): "StreamEpisode",
  // "Identify" or "ListModels".
  void MalformedMessage(const std::string& method);
  // Replaces wentwrong_model_info with one series (value 1) per engine of
  // every set in `sets`, and makes the series of their engines and causes
  // (identifications by engine, cause and trigger; latencies by engine) at
  // zero. Series of sets no longer served stay: they are counters.
  void SetModels(const std::vector<v1::ModelSetSummary>& sets);

  // Everything in the Prometheus text format, version 0.0.4.
  std::string Serialize() const;
  const std::shared_ptr<prometheus::Registry>& registry() const {
    return registry_;
  }

 private:
  class Observer;

  void AddModelSeries(const v1::ModelSetSummary& set);

  std::shared_ptr<prometheus::Registry> registry_;
  prometheus::Counter& observations_;
  prometheus::Family<prometheus::Counter>& episodes_;
  prometheus::Family<prometheus::Counter>& identifications_;
  prometheus::Gauge& active_sessions_;
  prometheus::Family<prometheus::Histogram>& step_latency_;
  prometheus::Family<prometheus::Histogram>& identification_latency_;
  prometheus::Family<prometheus::Counter>& detections_;
  prometheus::Family<prometheus::Counter>& stream_errors_;
  prometheus::Counter& streams_resumed_;
  prometheus::Counter& answers_suppressed_;
  prometheus::Family<prometheus::Counter>& requests_refused_;
  prometheus::Family<prometheus::Counter>& limit_refusals_;
  prometheus::Family<prometheus::Gauge>& model_info_;
  prometheus::Family<prometheus::Counter>& model_reloads_;
  prometheus::Family<prometheus::Counter>& model_versions_;
  prometheus::Family<prometheus::Counter>& malformed_;
  prometheus::Family<prometheus::Counter>& raw_samples_;
  prometheus::Family<prometheus::Counter>& raw_missing_;
  prometheus::Family<prometheus::Counter>& raw_ticks_;
  // wentwrong_raw_samples_total{sensor, outcome}: [sensor][accepted,
  // refused, late]; wentwrong_raw_missing_ticks_total{sensor}; and
  // wentwrong_raw_ticks_total{outcome}: [fused, dropped]. Made at start.
  prometheus::Counter* raw_sample_series_[fusion::kNumRawSensors][3] = {};
  prometheus::Counter* raw_missing_series_[fusion::kNumRawSensors] = {};
  prometheus::Counter* raw_tick_series_[2] = {};
  prometheus::Counter* raw_refused_no_kind_ = nullptr;  // sensor "none"

  std::mutex models_mu_;
  std::vector<prometheus::Gauge*> model_info_series_
      ABSL_GUARDED_BY(models_mu_);
};

}  // namespace wentwrong::service
