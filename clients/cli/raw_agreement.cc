#include "clients/cli/raw_agreement.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "engine/data/raw_stream.h"
#include "engine/model/loader.h"
#include "service/serving_models.h"

namespace wentwrong::cli {
namespace {

namespace fs = std::filesystem;

// Keeps every observation the session stepped (the server's fusion, for
// the raw form): it watches its one session.
class StepRecorder final : public service::SessionObserver {
 public:
  void OnStep(const std::vector<std::string>&,
              const std::vector<double>&) override {}
  void OnRefused(int) override {}
  void OnDetection(const v1::Detection&) override {}
  void OnIdentification(const v1::Identification&,
                        const std::vector<double>&) override {}
  const std::atomic<bool>* WatchFlag(const v1::SessionInfo&) override {
    return &watch_;
  }
  void OnWatchedStep(const v1::SessionInfo&, const v1::Observation& o,
                     const v1::StepResult&) override {
    observations.push_back(o);
  }

  std::vector<v1::Observation> observations;

 private:
  std::atomic<bool> watch_{true};
};

}  // namespace

SessionRun RunInProcess(
    const std::vector<v1::EpisodeRequest>& requests,
    const std::shared_ptr<const service::ServingModelSet>& models,
    const service::SessionOptions& options) {
  SessionRun run;
  StepRecorder recorder;
  absl::StatusOr<std::unique_ptr<service::Session>> session =
      service::Session::Create(requests[0].start(), models, options, &recorder);
  if (!session.ok()) {
    v1::EpisodeResponse& e = run.errors.emplace_back();
    e.mutable_error()->set_code(static_cast<int>(session.status().code()));
    e.mutable_error()->set_message(std::string(session.status().message()));
    return run;
  }
  std::vector<v1::EpisodeResponse> answers;
  for (size_t i = 1; i < requests.size(); ++i) {
    answers.clear();
    (*session)->Handle(requests[i], &answers);
    for (v1::EpisodeResponse& a : answers) {
      if (a.has_error()) run.errors.push_back(a);
      if (a.has_identification() &&
          a.identification().trigger() == v1::Identification::TRIGGER_END) {
        run.identification = a.identification();
      }
    }
  }
  session->reset();
  run.observations = std::move(recorder.observations);
  return run;
}

namespace {

// The consensus onset: the earliest onset among the verdicts of the cause.
std::string Verdict(const std::optional<v1::Identification>& id) {
  if (!id.has_value()) return "-";
  double onset = INFINITY;
  for (const v1::EngineVerdict& v : id->verdicts()) {
    if (v.cause() == id->cause() && v.has_onset_t()) {
      onset = std::min(onset, v.onset_t());
    }
  }
  return std::isfinite(onset) ? absl::StrFormat("%s @%.1f", id->cause(), onset)
                              : id->cause();
}

// How often, over the steps both forms made at the same time, the raw
// form's fused value differs from the recorded one.
struct ModalityTally {
  static constexpr int kCount = 8;
  static constexpr const char* kNames[kCount] = {
      "sound",        "gripper state", "finger (>5)",     "force (>5)",
      "laser (>1cm)", "existence",     "position (>2cm)", "on relation"};
  uint64_t differ[kCount] = {};
  uint64_t compared[kCount] = {};
  uint64_t steps_fused = 0, steps_raw = 0, paired = 0;
  // Which sound the raw form heard for each recorded sound.
  std::map<std::pair<int, int>, uint64_t> sound;

  void Count(int i, bool differs) {
    ++compared[i];
    differ[i] += differs;
  }

  void Compare(const v1::ManipulationObservation& f,
               const v1::ManipulationObservation& r) {
    Count(0, f.sound() != r.sound());
    ++sound[{f.sound(), r.sound()}];
    Count(1, f.gripper() != r.gripper());
    Count(2, std::fabs(f.finger_position() - r.finger_position()) > 5);
    Count(3, std::fabs(f.gripper_force() - r.gripper_force()) > 5);
    Count(4, std::fabs(f.laser_distance_m() - r.laser_distance_m()) > 0.01);
    for (const v1::ObjectBelief& fo : f.objects()) {
      const v1::ObjectBelief* ro = nullptr;
      for (const v1::ObjectBelief& o : r.objects()) {
        if (o.id() == fo.id()) ro = &o;
      }
      Count(5, ro == nullptr || ro->existence() != fo.existence());
      if (ro == nullptr) continue;
      const double dx = fo.position().x() - ro->position().x();
      const double dy = fo.position().y() - ro->position().y();
      const double dz = fo.position().z() - ro->position().z();
      Count(6, std::sqrt(dx * dx + dy * dy + dz * dz) > 0.02);
      Count(7, fo.on() != ro->on());
    }
  }

  void Add(const std::vector<v1::Observation>& fused,
           const std::vector<v1::Observation>& raw) {
    steps_fused += fused.size();
    steps_raw += raw.size();
    size_t j = 0;
    for (const v1::Observation& f : fused) {
      while (j < raw.size() && raw[j].t() < f.t() - 1e-6) ++j;
      if (j >= raw.size() || raw[j].t() > f.t() + 1e-6) continue;
      ++paired;
      Compare(f.manipulation(), raw[j].manipulation());
    }
  }
};

std::string SoundName(int sound) {
  std::string name = v1::SoundClass_Name(static_cast<v1::SoundClass>(sound));
  return name.rfind("SOUND_CLASS_", 0) == 0 ? name.substr(12) : name;
}

}  // namespace

int RunRawAgreement(const Dataset& dataset, const fs::path& dir,
                    const RawAgreementOptions& options) {
  absl::StatusOr<model::LoadedModelSet> loaded =
      model::LoadModelSet(options.models, options.model_set);
  absl::StatusOr<std::shared_ptr<const service::ServingModelSet>> models =
      loaded.ok() ? service::ServingModelSet::Create(*std::move(loaded))
                  : loaded.status();
  if (!models.ok()) {
    std::fprintf(stderr, "wentwrong replay: %s\n",
                 std::string(models.status().message()).c_str());
    return 1;
  }
  std::printf("== fused and raw forms of %zu episodes on %s/%s%s\n",
              dataset.episodes.size(), (*models)->set.name.c_str(),
              (*models)->set.version.c_str(),
              (*models)->sound != nullptr ? "" : " (no sound classifier)");
  std::printf("%-24s %-22s %-16s %-16s %s\n", "episode", "truth", "fused",
              "raw", "");
  int compared = 0, agree = 0, failed = 0, raw_right = 0, fused_right = 0;
  ModalityTally tally;
  for (const Episode& e : dataset.episodes) {
    absl::StatusOr<std::vector<v1::RawSample>> raw =
        ReadRawStream(RawStreamPath(dir, e.info.id()));
    if (!raw.ok()) {
      std::printf("%-24s no raw stream: %s\n", e.info.id().c_str(),
                  std::string(raw.status().message()).c_str());
      ++failed;
      continue;
    }
    const SessionRun fused = RunInProcess(
        client::EpisodeRequests(e, options.requests), *models, options.session);
    const SessionRun raw_run =
        RunInProcess(client::RawEpisodeRequests(e, *raw, options.requests),
                     *models, options.session);
    tally.Add(fused.observations, raw_run.observations);
    std::string truth = e.info.cause();
    if (e.info.has_onset_t()) {
      truth += absl::StrFormat(" @%.1f", e.info.onset_t());
    }
    const bool both = fused.identification && raw_run.identification;
    const bool same = both && fused.identification->cause() ==
                                  raw_run.identification->cause();
    std::string note = !both ? "FAILED" : same ? "agree" : "DIFFER";
    if (!fused.errors.empty() || !raw_run.errors.empty()) {
      note += absl::StrFormat(
          " (%zu fused, %zu raw requests refused: %s)", fused.errors.size(),
          raw_run.errors.size(),
          (raw_run.errors.empty() ? fused.errors[0] : raw_run.errors[0])
              .error()
              .message());
      ++failed;
    }
    std::printf("%-24s %-22s %-16s %-16s %s\n", e.info.id().c_str(),
                truth.c_str(), Verdict(fused.identification).c_str(),
                Verdict(raw_run.identification).c_str(), note.c_str());
    if (!both) continue;
    ++compared;
    agree += same;
    fused_right += fused.identification->cause() == e.info.cause();
    raw_right += raw_run.identification->cause() == e.info.cause();
  }
  const auto pct = [](uint64_t a, uint64_t b) {
    return b > 0 ? 100.0 * static_cast<double>(a) / static_cast<double>(b)
                 : 0.0;
  };
  std::printf(
      "\n== agreement: %d/%d episodes (%.1f%%); truth: fused %d/%d, raw "
      "%d/%d\n",
      agree, compared, pct(agree, compared), fused_right, compared, raw_right,
      compared);
  std::printf(
      "== steps: %llu fused, %llu raw, %llu at the same time; raw fusion "
      "differs from the recorded on\n",
      static_cast<unsigned long long>(tally.steps_fused),
      static_cast<unsigned long long>(tally.steps_raw),
      static_cast<unsigned long long>(tally.paired));
  for (int i = 0; i < ModalityTally::kCount; ++i) {
    std::printf("  %-16s %6.2f%% (%llu of %llu)\n", ModalityTally::kNames[i],
                pct(tally.differ[i], tally.compared[i]),
                static_cast<unsigned long long>(tally.differ[i]),
                static_cast<unsigned long long>(tally.compared[i]));
  }
  std::printf("  sound heard (recorded -> raw):");
  for (const auto& [pair, n] : tally.sound) {
    if (pair.first == pair.second) continue;
    std::printf(" %s->%s %llu", SoundName(pair.first).c_str(),
                SoundName(pair.second).c_str(),
                static_cast<unsigned long long>(n));
  }
  std::printf("\n");
  return failed > 0 ? 1 : 0;
}

}  // namespace wentwrong::cli
