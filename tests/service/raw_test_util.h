// Simulated episodes with their raw sensor streams, for the tests of raw
// samples in sessions and through the server.
#pragma once

#include <atomic>
#include <string>
#include <vector>

#include "engine/data/dataset.h"
#include "service/session.h"
#include "wentwrong/v1/raw.pb.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::testing {

struct RawEpisode {
  Episode episode;                 // as recorded (fused observations)
  std::vector<v1::RawSample> raw;  // the raw streams behind it, in order
};

// Three simulated episodes (seed 11: one DIS, one LOC, one UNB), made once
// per process; their raw streams are sim::MakeRawStreams' with its
// default options.
const std::vector<RawEpisode>& RawEpisodes();

// The episode's raw form: Start (seq 1), its raw samples and the plan
// events derived from its recorded actions merged by time, End
// (client::RawEpisodeRequests).
std::vector<v1::EpisodeRequest> RawStream(const RawEpisode& e);

// Hears everything a session reports: the refusals' codes, the raw
// fusion counters added up, and (watching every step) each stepped
// observation.
class RawRecorder : public service::SessionObserver {
 public:
  void OnStep(const std::vector<std::string>&,
              const std::vector<double>&) override {}
  void OnRefused(int code) override { refused.push_back(code); }
  void OnDetection(const v1::Detection&) override {}
  void OnIdentification(const v1::Identification&,
                        const std::vector<double>&) override {}
  void OnRawCounts(const service::RawCounts& delta) override {
    ++raw_reports;
    for (int i = 0; i < fusion::kNumRawSensors; ++i) {
      total.fusion.accepted[i] += delta.fusion.accepted[i];
      total.fusion.refused[i] += delta.fusion.refused[i];
      total.fusion.late[i] += delta.fusion.late[i];
      total.fusion.missing[i] += delta.fusion.missing[i];
    }
    total.fusion.ticks += delta.fusion.ticks;
    total.fusion.refused_no_kind += delta.fusion.refused_no_kind;
    total.dropped_ticks += delta.dropped_ticks;
  }
  const std::atomic<bool>* WatchFlag(const v1::SessionInfo&) override {
    return &watch_;
  }
  void OnWatchedStep(const v1::SessionInfo&, const v1::Observation& o,
                     const v1::StepResult&) override {
    stepped.push_back(o);
  }

  std::vector<int> refused;
  service::RawCounts total;
  int raw_reports = 0;
  std::vector<v1::Observation> stepped;

 private:
  std::atomic<bool> watch_{true};
};

}  // namespace wentwrong::testing
