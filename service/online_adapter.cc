#include "service/online_adapter.h"

#include <algorithm>
#include <iostream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "engine/core/status_macros.h"
#include "engine/identify/crf/crf_arow_trainer.h"
#include "engine/identify/crf/crf_engine.h"
#include "engine/model/model_set.h"
#include "engine/train/train.h"
#include "nlohmann/json.hpp"
#include "service/store/feedback.h"

namespace wentwrong::service {
namespace {

void Log(const std::string& line) {
  std::cerr << "wentwrongd: --adapt-online: " << line << "\n";
}

// The AROW options the bundle was trained with (variance, gamma).
crf::ArowOptions OptionsOf(const v1::ModelBundle& bundle) {
  crf::ArowOptions options;
  const auto& h = bundle.hyperparameters();
  if (auto it = h.find("variance"); it != h.end())
    options.variance = it->second;
  if (auto it = h.find("gamma"); it != h.end()) options.gamma = it->second;
  if (auto it = h.find("inverse_variance_update"); it != h.end()) {
    options.inverse_variance_update = it->second != 0;
  }
  return options;
}

// The recorded episode labelled by `feedback`, as a one-episode data set
// with the set's classes.
Dataset Labelled(const v1::EpisodeRecord& record, const v1::Feedback& feedback,
                 const std::vector<std::string>& classes) {
  Dataset d;
  for (const std::string& c : classes) d.info.add_classes(c);
  d.info.set_observation_kind("manipulation");
  const store::StepLabels labels = store::LabelSteps(record, feedback);
  Episode& e = d.episodes.emplace_back();
  e.info.set_id("adapt");
  e.info.set_cause(labels.cause);
  e.info.set_steps(record.steps_size());
  for (int i = 0; i < record.steps_size(); ++i) {
    v1::EpisodeStep& step = e.steps.emplace_back();
    *step.mutable_observation() = record.steps(i).observation();
    step.set_label(static_cast<uint32_t>(i) >= labels.onset_step ? labels.cause
                                                                 : classes[0]);
  }
  return d;
}

}  // namespace

OnlineAdapter::OnlineAdapter(OnlineAdapterOptions options,
                             const ModelRegistry* registry,
                             std::function<void()> reload)
    : options_(std::move(options)),
      registry_(registry),
      reload_(std::move(reload)),
      worker_([this] { Loop(); }) {}

OnlineAdapter::~OnlineAdapter() { Stop(); }

void OnlineAdapter::Enqueue(const store::StoredEpisode& episode,
                            const v1::Feedback& feedback) {
  std::lock_guard<std::mutex> lock(mu_);
  if (stopping_ ||
      static_cast<int>(queue_.size()) >= std::max(1, options_.max_pending)) {
    ++skipped_;
    Log(absl::StrFormat("record #%d (%s): not applied, %s",
                        episode.entry.record_id(),
                        episode.record.start().episode_id(),
                        stopping_ ? "stopping" : "--adapt-queue is full"));
    return;
  }
  queue_.push_back({episode, feedback});
  changed_.notify_all();
}

void OnlineAdapter::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_ && !worker_.joinable()) return;
    stopping_ = true;
    for (const Job& job : queue_) {
      ++skipped_;
      Log(absl::StrFormat("record #%d: not applied, stopping",
                          job.episode.entry.record_id()));
    }
    queue_.clear();
    changed_.notify_all();
  }
  if (worker_.joinable()) worker_.join();
}

uint64_t OnlineAdapter::adapted() const {
  std::lock_guard<std::mutex> lock(mu_);
  return adapted_;
}

uint64_t OnlineAdapter::skipped() const {
  std::lock_guard<std::mutex> lock(mu_);
  return skipped_;
}

void OnlineAdapter::Loop() {
  for (;;) {
    Job job;
    {
      std::unique_lock<std::mutex> lock(mu_);
      changed_.wait(lock, [this] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;
      job = std::move(queue_.front());
      queue_.pop_front();
    }
    absl::StatusOr<std::string> version = Adapt(job.episode, job.feedback);
    std::lock_guard<std::mutex> lock(mu_);
    if (version.ok()) {
      ++adapted_;
    } else {
      ++skipped_;
      Log(absl::StrFormat(
          "record #%d (%s): not applied: %s", job.episode.entry.record_id(),
          job.episode.record.start().episode_id(), version.status().message()));
    }
  }
}

absl::StatusOr<std::string> OnlineAdapter::Adapt(
    const store::StoredEpisode& episode, const v1::Feedback& feedback) {
  std::lock_guard<std::mutex> one_at_a_time(write_mu_);
  const v1::EpisodeRecord& record = episode.record;
  if (record.truncated() || record.steps_size() == 0 ||
      !record.steps(0).observation().has_manipulation()) {
    return absl::FailedPreconditionError(
        "the recording is truncated, has no steps or generic observations");
  }
  WW_ASSIGN_OR_RETURN(std::shared_ptr<const ServingModelSet> served,
                      registry_->Find(record.session().model_set()));
  const model::LoadedModelSet& set = served->set;
  if (std::find(set.classes.begin(), set.classes.end(), feedback.cause()) ==
      set.classes.end()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "cause ", feedback.cause(), " is not a class of ", set.name, "/",
        set.version, ": it becomes one at the next wentwrong promote"));
  }
  WW_ASSIGN_OR_RETURN(model::ModelSetVersion version,
                      model::ReadVersion(set.dir));
  auto arow = std::find_if(
      version.bundles.begin(), version.bundles.end(),
      [](const v1::ModelBundle& b) { return b.engine() == crf::kArowEngine; });
  if (arow == version.bundles.end()) {
    return absl::FailedPreconditionError(absl::StrCat(
        set.name, "/", set.version, " has no ", crf::kArowEngine, " engine"));
  }
  const Dataset labelled = Labelled(record, feedback, set.classes);
  WW_ASSIGN_OR_RETURN(std::vector<LabelledSequence> sequences,
                      train::EncodeEpisodes(*arow, labelled, {0}));
  int passes = 0;
  int64_t remaining = 0;
  WW_ASSIGN_OR_RETURN(
      v1::ModelBundle adapted,
      crf::AdaptArowBundle(*arow, sequences[0], OptionsOf(*arow),
                           options_.max_passes, &passes, &remaining));
  WW_ASSIGN_OR_RETURN(model::VersionWriter writer,
                      model::VersionWriter::Begin(options_.root, set.name));
  absl::Status s = absl::OkStatus();
  for (const v1::ModelBundle& b : version.bundles) {
    if (s.ok()) s = writer.Add(b.engine() == crf::kArowEngine ? adapted : b);
  }
  for (const auto& [key, value] : version.fields) {
    if (s.ok() && key != "adaptation") s = writer.SetField(key, value);
  }
  nlohmann::ordered_json json;
  json["from_version"] = set.version;
  json["engine"] = crf::kArowEngine;
  json["record_id"] = episode.entry.record_id();
  json["episode_id"] = record.start().episode_id();
  json["cause"] = feedback.cause();
  json["principal"] = feedback.principal();
  json["at_us"] = feedback.at_us();
  json["passes"] = passes;
  json["wrong_steps_in_last_pass"] = remaining;
  if (s.ok()) {
    s = writer.SetField(
        "adaptation",
        json.dump(-1, ' ', false,
                  nlohmann::ordered_json::error_handler_t::replace));
  }
  if (s.ok()) s = writer.Commit();
  if (!s.ok()) {
    std::error_code ec;
    std::filesystem::remove_all(writer.dir(), ec);
    return s;
  }
  Log(absl::StrFormat(
      "record #%d (%s) labelled %s: %s/%s adapted in %d passes as version "
      "%s",
      episode.entry.record_id(), record.start().episode_id(), feedback.cause(),
      set.name, set.version, passes, writer.version()));
  if (reload_) reload_();
  return writer.version();
}

}  // namespace wentwrong::service
