// import-rosbag: a bag's episodes (ReadBagEpisodes) as a data set. No ROS
// header here: this compiles as C++20 with the fusion's headers.
#include <algorithm>
#include <exception>
#include <fstream>
#include <map>
#include <memory>
#include <set>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "clients/ros/bag/bag.h"
#include "clients/ros/core/episode_assembler.h"
#include "engine/data/raw_stream.h"
#include "engine/fusion/raw_fusion.h"
#include "engine/model/bundle_file.h"

namespace wentwrong::ros_bridge {
namespace {

// The simulator's order of samples at the same time (raw_streams.h).
int KindRank(const v1::RawSample& s) {
  switch (s.kind_case()) {
    case v1::RawSample::kAudio:
      return 0;
    case v1::RawSample::kGripper:
      return 1;
    case v1::RawSample::kLaser:
      return 2;
    case v1::RawSample::kObjects:
      return 3;
    case v1::RawSample::KIND_NOT_SET:
      break;
  }
  return 4;
}

struct Label {
  std::string cause;
  std::optional<double> onset_t;
  std::string scenario;
};

absl::StatusOr<std::map<std::string, Label>> ReadLabelsCsv(
    const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) {
    return absl::NotFoundError(
        absl::StrCat(path.string(), ": cannot read the labels CSV"));
  }
  std::map<std::string, Label> labels;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::string where = absl::StrCat(path.string(), ":", number);
    std::vector<std::string> cells = absl::StrSplit(line, ',');
    if (number == 1) {
      if (cells.size() < 3 || cells[0] != "episode_id" || cells[1] != "cause" ||
          cells[2] != "onset_t" ||
          (cells.size() == 4 && cells[3] != "scenario") || cells.size() > 4) {
        return absl::InvalidArgumentError(absl::StrCat(
            where, ": the header must be episode_id,cause,onset_t[,scenario]"));
      }
      continue;
    }
    if (line.empty()) continue;
    if (cells.size() < 3 || cells.size() > 4) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": ", cells.size(), " cells (want 3 or 4)"));
    }
    Label label;
    label.cause = cells[1];
    if (!cells[2].empty()) {
      double onset = 0;
      if (!absl::SimpleAtod(cells[2], &onset) || !std::isfinite(onset) ||
          onset < 0) {
        return absl::InvalidArgumentError(absl::StrCat(
            where, ": onset_t \"", cells[2], "\" is not a time >= 0"));
      }
      label.onset_t = onset;
    }
    if (cells.size() == 4) label.scenario = cells[3];
    if (cells[0].empty() || !labels.emplace(cells[0], label).second) {
      return absl::InvalidArgumentError(absl::StrCat(
          where, ": episode_id \"", cells[0], "\" is empty or given twice"));
    }
  }
  return labels;
}

// The observations wentwrongd would fuse from a raw episode: RawFusion's
// ticks with the plan's action at each tick (service/session.cc applies a
// plan event to the ticks from its time on).
std::vector<v1::Observation> Fuse(const std::vector<v1::RawSample>& raw,
                                  const std::vector<v1::PlanEvent>& plan,
                                  const fusion::SoundClassifier* sound,
                                  uint64_t* refused) {
  fusion::RawFusion fusion(fusion::RawFusionOptions(), sound);
  std::vector<v1::Observation> ticks;
  for (const v1::RawSample& sample : raw) {
    if (fusion.Add(sample, &ticks).has_value()) ++*refused;
  }
  fusion.Flush(&ticks);
  v1::ActionState action;
  size_t p = 0;
  for (v1::Observation& tick : ticks) {
    while (p < plan.size() && plan[p].t() <= tick.t() + 1e-9) {
      const v1::PlanEvent& e = plan[p++];
      if (e.kind() == v1::PlanEvent::KIND_ACTION_START) action = e.action();
      if (e.kind() == v1::PlanEvent::KIND_ACTION_PHASE) {
        action.set_phase(e.action().phase());
      }
      if (e.kind() == v1::PlanEvent::KIND_ACTION_END) action.Clear();
    }
    *tick.mutable_manipulation()->mutable_action() = action;
  }
  return ticks;
}

}  // namespace

absl::Status ImportBag(const std::filesystem::path& bag,
                       const BridgeMapping& mapping,
                       const BagImportOptions& options,
                       const std::filesystem::path& out, std::string* summary) {
  std::map<std::string, Label> labels;
  std::vector<EpisodeLabel> topic_labels;
  if (!options.labels_csv.empty()) {
    absl::StatusOr<std::map<std::string, Label>> csv =
        ReadLabelsCsv(options.labels_csv);
    if (!csv.ok()) return csv.status();
    labels = *std::move(csv);
  } else if (mapping.label_topic.empty()) {
    return absl::InvalidArgumentError(
        "import-rosbag: no labels: give --labels CSV or a label_topic in the "
        "mapping");
  }
  absl::StatusOr<std::vector<BagEpisode>> episodes = ReadBagEpisodes(
      bag, mapping, options.labels_csv.empty() ? &topic_labels : nullptr);
  if (!episodes.ok()) return episodes.status();
  for (const EpisodeLabel& l : topic_labels) {
    labels[l.episode_id] = Label{l.cause, l.onset_t, l.scenario};
  }
  std::unique_ptr<fusion::SoundClassifier> sound;
  if (!options.sound_bundle.empty()) {
    absl::StatusOr<v1::ModelBundle> bundle =
        model::LoadBundle(options.sound_bundle);
    if (!bundle.ok()) return bundle.status();
    absl::StatusOr<std::unique_ptr<fusion::SoundClassifier>> classifier =
        fusion::SoundClassifier::FromBundle(*bundle);
    if (!classifier.ok()) return classifier.status();
    sound = *std::move(classifier);
  }
  Dataset dataset;
  dataset.info.set_name(options.name);
  dataset.info.set_source(options.source);
  for (const std::string& c : options.classes) dataset.info.add_classes(c);
  const bool generic = mapping.Find(Feed::kGeneric) != nullptr;
  dataset.info.set_observation_kind(generic ? kGenericKind : kManipulationKind);
  if (generic) {
    for (const std::string& c : mapping.Find(Feed::kGeneric)->columns) {
      dataset.info.add_numeric_names(c);
    }
  }
  std::map<std::string, std::vector<v1::RawSample>> raws;
  uint64_t refused = 0;
  std::set<std::string> seen;
  for (const BagEpisode& be : *episodes) {
    auto label = labels.find(be.id);
    if (label == labels.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat(bag.string(), ": episode ", be.id, " has no label (",
                       options.labels_csv.empty() ? mapping.label_topic
                                                  : options.labels_csv.string(),
                       ")"));
    }
    if (!seen.insert(be.id).second) {
      return absl::InvalidArgumentError(
          absl::StrCat(bag.string(), ": episode ", be.id, " starts twice"));
    }
    std::vector<v1::RawSample> raw;
    std::vector<v1::PlanEvent> plan;
    std::vector<v1::Observation> observations;
    for (const v1::EpisodeRequest& r : be.requests) {
      if (r.has_raw()) raw.push_back(r.raw());
      if (r.has_plan()) plan.push_back(r.plan());
      if (r.has_observation()) observations.push_back(r.observation());
    }
    if (mapping.raw()) {
      std::stable_sort(raw.begin(), raw.end(),
                       [](const v1::RawSample& a, const v1::RawSample& b) {
                         if (a.t() != b.t()) return a.t() < b.t();
                         return KindRank(a) < KindRank(b);
                       });
      observations = Fuse(raw, plan, sound.get(), &refused);
    }
    Episode& episode = dataset.episodes.emplace_back();
    episode.info.set_id(be.id);
    episode.info.set_scenario(label->second.scenario);
    episode.info.set_cause(label->second.cause);
    if (ClassIndex(dataset.info, label->second.cause) < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(bag.string(), ": episode ", be.id, ": cause \"",
                       label->second.cause, "\" is not one of the classes (",
                       absl::StrJoin(options.classes, ", "), ")"));
    }
    const bool anomalous = label->second.onset_t.has_value() &&
                           label->second.cause != options.classes[0];
    if (anomalous) episode.info.set_onset_t(*label->second.onset_t);
    for (v1::Observation& o : observations) {
      v1::EpisodeStep& step = episode.steps.emplace_back();
      const bool after = anomalous && o.t() >= *label->second.onset_t - 1e-9;
      if (after && !episode.info.has_onset_step()) {
        episode.info.set_onset_step(
            static_cast<int32_t>(episode.steps.size() - 1));
      }
      step.set_label(after ? label->second.cause : options.classes[0]);
      *step.mutable_observation() = std::move(o);
    }
    episode.info.set_steps(static_cast<uint32_t>(episode.steps.size()));
    if (mapping.raw()) raws[be.id] = std::move(raw);
  }
  for (const auto& [id, label] : labels) {
    if (!seen.count(id)) {
      return absl::InvalidArgumentError(
          absl::StrCat("import-rosbag: label of episode ", id,
                       " but no such episode in ", bag.string()));
    }
  }
  absl::Status written = WriteDataset(dataset, out);
  if (!written.ok()) return written;
  for (const auto& [id, raw] : raws) {
    written = WriteRawStream(RawStreamPath(out, id), raw);
    if (!written.ok()) return written;
  }
  *summary = absl::StrCat(
      "imported ", dataset.episodes.size(), " episodes from ", bag.string(),
      " to ", out.string(),
      mapping.raw() ? " (raw streams, fused as wentwrongd "
                      "fuses them)"
                    : "",
      refused > 0 ? absl::StrCat("; ", refused, " raw samples refused") : "");
  return absl::OkStatus();
}

}  // namespace wentwrong::ros_bridge
