#include "service/metrics.h"

#include <cctype>
#include <sstream>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "engine/identify/verdict.h"
#include "prometheus/text_serializer.h"
#include "service/security/limits.h"
#include "service/status_codes.h"

namespace wentwrong::service {
namespace {

using prometheus::BuildCounter;
using prometheus::BuildGauge;
using prometheus::BuildHistogram;
using prometheus::Counter;
using prometheus::Family;
using prometheus::Histogram;

// 1 µs .. 1 s in steps of 1, 2.5, 5 per decade.
const Histogram::BucketBoundaries& LatencyBuckets() {
  static const Histogram::BucketBoundaries* const kBuckets =
      new Histogram::BucketBoundaries{
          1e-6,   2.5e-6, 5e-6, 1e-5,   2.5e-5, 5e-5, 1e-4, 2.5e-4, 5e-4, 1e-3,
          2.5e-3, 5e-3,   1e-2, 2.5e-2, 5e-2,   0.1,  0.25, 0.5,    1.0};
  return *kBuckets;
}

// "SOURCE_NOMINAL_MODEL" -> "nominal_model".
std::string EnumLabel(const std::string& name, const std::string& prefix) {
  std::string label = name;
  if (absl::StartsWith(label, prefix)) label = label.substr(prefix.size());
  return absl::AsciiStrToLower(label);
}

const char* OutcomeLabel(EpisodeOutcome outcome) {
  switch (outcome) {
    case EpisodeOutcome::kIdentified:
      return "identified";
    case EpisodeOutcome::kError:
      return "error";
    case EpisodeOutcome::kCancelled:
      return "cancelled";
    case EpisodeOutcome::kIdle:
      return "idle";
  }
  return "error";
}

}  // namespace

// One session's view: label children resolved once, then plain increments.
class Metrics::Observer final : public SessionObserver {
 public:
  explicit Observer(Metrics* metrics) : metrics_(metrics) {}

  void OnStep(const std::vector<std::string>& engines,
              const std::vector<double>& seconds) override {
    if (step_latency_.size() != engines.size()) {
      step_latency_.clear();
      for (const std::string& engine : engines) {
        step_latency_.push_back(&metrics_->step_latency_.Add(
            {{"engine", engine}}, LatencyBuckets()));
      }
    }
    metrics_->observations_.Increment();
    for (size_t i = 0; i < seconds.size() && i < step_latency_.size(); ++i) {
      step_latency_[i]->Observe(seconds[i]);
    }
  }

  void OnRefused(int code) override {
    metrics_->requests_refused_.Add({{"code", GrpcCodeName(code)}}).Increment();
  }

  void OnDetection(const v1::Detection& detection) override {
    const std::string source =
        EnumLabel(v1::Detection::Source_Name(detection.source()), "SOURCE_");
    metrics_->detections_.Add({{"source", source}}).Increment();
  }

  void OnIdentification(const v1::Identification& identification,
                        const std::vector<double>& seconds) override {
    const std::string trigger = EnumLabel(
        v1::Identification::Trigger_Name(identification.trigger()), "TRIGGER_");
    for (int i = 0; i < identification.verdicts_size(); ++i) {
      const v1::EngineVerdict& verdict = identification.verdicts(i);
      metrics_->identifications_
          .Add({{"engine", verdict.engine()},
                {"cause", verdict.cause()},
                {"trigger", trigger}})
          .Increment();
      if (static_cast<size_t>(i) < seconds.size()) {
        metrics_->identification_latency_
            .Add({{"engine", verdict.engine()}}, LatencyBuckets())
            .Observe(seconds[i]);
      }
    }
    // The service's answer: the vote over the engines.
    metrics_->identifications_
        .Add({{"engine", "vote"},
              {"cause", identification.cause()},
              {"trigger", trigger}})
        .Increment();
  }

  void OnRawCounts(const RawCounts& delta) override {
    for (int i = 0; i < fusion::kNumRawSensors; ++i) {
      const uint64_t counts[3] = {delta.fusion.accepted[i],
                                  delta.fusion.refused[i],
                                  delta.fusion.late[i]};
      for (int k = 0; k < 3; ++k) {
        if (counts[k] != 0) {
          metrics_->raw_sample_series_[i][k]->Increment(
              static_cast<double>(counts[k]));
        }
      }
      if (delta.fusion.missing[i] != 0) {
        metrics_->raw_missing_series_[i]->Increment(
            static_cast<double>(delta.fusion.missing[i]));
      }
    }
    if (delta.fusion.refused_no_kind != 0) {
      metrics_->raw_refused_no_kind_->Increment(
          static_cast<double>(delta.fusion.refused_no_kind));
    }
    if (delta.fusion.ticks != 0) {
      metrics_->raw_tick_series_[0]->Increment(
          static_cast<double>(delta.fusion.ticks));
    }
    if (delta.dropped_ticks != 0) {
      metrics_->raw_tick_series_[1]->Increment(
          static_cast<double>(delta.dropped_ticks));
    }
  }

 private:
  Metrics* const metrics_;
  std::vector<Histogram*> step_latency_;
};

Metrics::Metrics()
    : registry_(std::make_shared<prometheus::Registry>()),
      observations_(BuildCounter()
                        .Name("wentwrong_observations_total")
                        .Help("Observations accepted and stepped.")
                        .Register(*registry_)
                        .Add({})),
      episodes_(BuildCounter()
                    .Name("wentwrong_episodes_total")
                    .Help("Episodes (streams and whole-episode calls) by "
                          "how they ended.")
                    .Register(*registry_)),
      identifications_(BuildCounter()
                           .Name("wentwrong_identifications_total")
                           .Help("Identifications by engine (vote: the "
                                 "combined answer), cause and trigger.")
                           .Register(*registry_)),
      active_sessions_(BuildGauge()
                           .Name("wentwrong_active_sessions")
                           .Help("Sessions open now.")
                           .Register(*registry_)
                           .Add({})),
      step_latency_(BuildHistogram()
                        .Name("wentwrong_step_latency_seconds")
                        .Help("Time an engine took for one observation.")
                        .Register(*registry_)),
      identification_latency_(
          BuildHistogram()
              .Name("wentwrong_identification_latency_seconds")
              .Help("Time an engine took to label a whole history.")
              .Register(*registry_)),
      detections_(BuildCounter()
                      .Name("wentwrong_detections_total")
                      .Help("First detections of an episode by source.")
                      .Register(*registry_)),
      stream_errors_(BuildCounter()
                         .Name("wentwrong_stream_errors_total")
                         .Help("Streams ended with a status other than OK, "
                               "by gRPC code.")
                         .Register(*registry_)),
      streams_resumed_(BuildCounter()
                           .Name("wentwrong_streams_resumed_total")
                           .Help("Streams started with Start.options.resume "
                                 "(a client resuming a broken stream).")
                           .Register(*registry_)
                           .Add({})),
      answers_suppressed_(
          BuildCounter()
              .Name("wentwrong_resume_answers_suppressed_total")
              .Help("Answers resumed streams made but did not send (the "
                    "client had them from an earlier stream).")
              .Register(*registry_)
              .Add({})),
      requests_refused_(BuildCounter()
                            .Name("wentwrong_requests_refused_total")
                            .Help("Requests answered with a RequestError, "
                                  "by gRPC code.")
                            .Register(*registry_)),
      limit_refusals_(BuildCounter()
                          .Name("wentwrong_limit_refusals_total")
                          .Help("Streams, messages and Identify calls refused "
                                "by a limit per connection or per token, by "
                                "limit.")
                          .Register(*registry_)),
      model_info_(BuildGauge()
                      .Name("wentwrong_model_info")
                      .Help("1 for every engine of every model set served.")
                      .Register(*registry_)),
      model_reloads_(BuildCounter()
                         .Name("wentwrong_model_reloads_total")
                         .Help("Model set reloads by result.")
                         .Register(*registry_)),
      model_versions_(BuildCounter()
                          .Name("wentwrong_model_versions_total")
                          .Help("Model set versions a reload met, by "
                                "outcome (loaded; broken: damaged and "
                                "passed over), each counted once.")
                          .Register(*registry_)),
      malformed_(BuildCounter()
                     .Name("wentwrong_malformed_messages_total")
                     .Help("gRPC requests whose bytes did not parse as the "
                           "method's message, by method.")
                     .Register(*registry_)),
      raw_samples_(BuildCounter()
                       .Name("wentwrong_raw_samples_total")
                       .Help("Raw sensor samples by sensor and outcome "
                             "(accepted; refused; late: accepted after their "
                             "tick closed; sensor none: a sample without a "
                             "kind).")
                       .Register(*registry_)),
      raw_missing_(BuildCounter()
                       .Name("wentwrong_raw_missing_ticks_total")
                       .Help("Fused ticks that held a sensor's last value "
                             "(no sample in their window), by sensor.")
                       .Register(*registry_)),
      raw_ticks_(BuildCounter()
                     .Name("wentwrong_raw_ticks_total")
                     .Help("Ticks fused from raw samples by outcome (fused; "
                           "dropped: not after the session's last step).")
                     .Register(*registry_)) {
  // Series that exist from the start, so that rates are defined at zero.
  for (EpisodeOutcome outcome :
       {EpisodeOutcome::kIdentified, EpisodeOutcome::kError,
        EpisodeOutcome::kCancelled, EpisodeOutcome::kIdle}) {
    episodes_.Add({{"outcome", OutcomeLabel(outcome)}});
  }
  model_reloads_.Add({{"result", "ok"}});
  model_reloads_.Add({{"result", "failed"}});
  for (const char* outcome : {"loaded", "broken"}) {
    model_versions_.Add({{"outcome", outcome}});
  }
  for (const char* method : {"StreamEpisode", "Identify", "ListModels"}) {
    malformed_.Add({{"method", method}});
  }
  static const char* const kSampleOutcomes[3] = {"accepted", "refused", "late"};
  for (int i = 0; i < fusion::kNumRawSensors; ++i) {
    const std::string sensor =
        fusion::RawSensorName(static_cast<fusion::RawSensor>(i));
    for (int k = 0; k < 3; ++k) {
      raw_sample_series_[i][k] = &raw_samples_.Add(
          {{"sensor", sensor}, {"outcome", kSampleOutcomes[k]}});
    }
    raw_missing_series_[i] = &raw_missing_.Add({{"sensor", sensor}});
  }
  raw_refused_no_kind_ =
      &raw_samples_.Add({{"sensor", "none"}, {"outcome", "refused"}});
  raw_tick_series_[0] = &raw_ticks_.Add({{"outcome", "fused"}});
  raw_tick_series_[1] = &raw_ticks_.Add({{"outcome", "dropped"}});
  // Refusals and stream errors by every gRPC code but OK, detections by
  // every source, refusals by every limit: a panel or an alert on a quiet
  // server reads 0, not "no data". The models' series come with SetModels.
  for (int code = 1; code <= kLastGrpcCode; ++code) {
    requests_refused_.Add({{"code", GrpcCodeName(code)}});
    stream_errors_.Add({{"code", GrpcCodeName(code)}});
  }
  for (int source = v1::Detection::Source_MIN;
       source <= v1::Detection::Source_MAX; ++source) {
    if (!v1::Detection::Source_IsValid(source) ||
        source == v1::Detection::SOURCE_UNSPECIFIED) {
      continue;
    }
    detections_.Add(
        {{"source", EnumLabel(v1::Detection::Source_Name(
                                  static_cast<v1::Detection::Source>(source)),
                              "SOURCE_")}});
  }
  for (int limit = 0; limit < security::kNumLimits; ++limit) {
    limit_refusals_.Add(
        {{"limit", security::LimitName(static_cast<security::Limit>(limit))}});
  }
}

std::unique_ptr<SessionObserver> Metrics::NewSessionObserver() {
  return std::make_unique<Observer>(this);
}

void Metrics::SessionOpened() { active_sessions_.Increment(); }
void Metrics::SessionClosed() { active_sessions_.Decrement(); }

void Metrics::EpisodeEnded(EpisodeOutcome outcome) {
  episodes_.Add({{"outcome", OutcomeLabel(outcome)}}).Increment();
}

void Metrics::StreamError(int code) {
  stream_errors_.Add({{"code", GrpcCodeName(code)}}).Increment();
}

void Metrics::StreamResumed() { streams_resumed_.Increment(); }

void Metrics::AnswersSuppressed(uint64_t n) {
  answers_suppressed_.Increment(static_cast<double>(n));
}

void Metrics::LimitRefused(const std::string& limit) {
  limit_refusals_.Add({{"limit", limit}}).Increment();
}

void Metrics::ModelReload(bool ok) {
  model_reloads_.Add({{"result", ok ? "ok" : "failed"}}).Increment();
}

void Metrics::ModelVersion(const std::string& outcome) {
  model_versions_.Add({{"outcome", outcome}}).Increment();
}

void Metrics::MalformedMessage(const std::string& method) {
  malformed_.Add({{"method", method}}).Increment();
}

void Metrics::SetModels(const std::vector<v1::ModelSetSummary>& sets) {
  std::lock_guard<std::mutex> lock(models_mu_);
  for (prometheus::Gauge* series : model_info_series_) {
    model_info_.Remove(series);
  }
  model_info_series_.clear();
  for (const v1::ModelSetSummary& set : sets) {
    for (const v1::EngineSummary& engine : set.engines()) {
      prometheus::Gauge& series =
          model_info_.Add({{"model_set", set.name()},
                           {"version", set.version()},
                           {"engine", engine.engine()}});
      series.Set(1);
      model_info_series_.push_back(&series);
    }
    AddModelSeries(set);
  }
}

void Metrics::AddModelSeries(const v1::ModelSetSummary& set) {
  std::vector<std::string> causes(set.classes().begin(), set.classes().end());
  causes.push_back(kUnknownCause);
  std::vector<std::string> engines;
  for (const v1::EngineSummary& engine : set.engines()) {
    engines.push_back(engine.engine());
    step_latency_.Add({{"engine", engine.engine()}}, LatencyBuckets());
    identification_latency_.Add({{"engine", engine.engine()}},
                                LatencyBuckets());
  }
  engines.push_back("vote");
  for (const std::string& engine : engines) {
    for (const std::string& cause : causes) {
      for (const char* trigger : {"detection", "end"}) {
        identifications_.Add(
            {{"engine", engine}, {"cause", cause}, {"trigger", trigger}});
      }
    }
  }
}

std::string Metrics::Serialize() const {
  prometheus::TextSerializer serializer;
  return serializer.Serialize(registry_->Collect());
}

}  // namespace wentwrong::service
