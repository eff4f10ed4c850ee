#include "service/store/export.h"

#include <algorithm>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "engine/data/raw_stream.h"
#include "service/store/feedback.h"

namespace wentwrong::store {
namespace {

// `id` made a safe data set file name (engine/data: letters, digits, _ . -;
// at most 200 bytes; not starting with a dot).
std::string SafeId(const std::string& episode_id, int64_t record_id) {
  std::string id;
  for (char c : episode_id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                    (c >= '0' && c <= '9') || c == '_' || c == '.' || c == '-';
    id += ok ? c : '_';
  }
  if (id.empty() || id.front() == '.') id = "e" + id;
  const std::string suffix = absl::StrCat("-r", record_id);
  if (id.size() + suffix.size() > 200) id.resize(200 - suffix.size());
  return id + suffix;
}

// The label an unlabelled episode gets from its served verdict.
v1::Feedback VerdictLabel(const v1::EpisodeRecord& record) {
  v1::Feedback label;
  const v1::Identification& last =
      record.identifications(record.identifications_size() - 1)
          .identification();
  label.set_cause(last.cause());
  return label;
}

void Collect(const v1::EpisodeRecord& record, std::vector<v1::RawSample>* raw) {
  for (const v1::EpisodeRequest& request : record.requests()) {
    if (request.has_raw()) raw->push_back(request.raw());
    if (request.has_raw_batch()) {
      for (const v1::RawSample& s : request.raw_batch().samples()) {
        raw->push_back(s);
      }
    }
  }
}

}  // namespace

absl::StatusOr<ExportResult> ExportEpisodes(EpisodeStore& store,
                                            const ExportOptions& options) {
  HistoryQuery query;
  query.since_us = options.since_us;
  query.until_us = options.until_us;
  if (options.labelled_only) query.labelled = true;
  query.page_size = 100;
  std::vector<int64_t> ids;
  for (;;) {
    absl::StatusOr<HistoryPage> page = store.List(query);
    if (!page.ok()) return page.status();
    for (const v1::HistoryEntry& e : page->entries)
      ids.push_back(e.record_id());
    if (page->next_before_record_id == 0) break;
    query.before_record_id = page->next_before_record_id;
  }
  std::sort(ids.begin(), ids.end());  // oldest first

  ExportResult result;
  v1::DatasetInfo& info = result.dataset.info;
  info.set_name(options.name);
  info.set_observation_kind(kManipulationKind);
  info.set_source("wentwrong export");
  for (const int64_t id : ids) {
    absl::StatusOr<StoredEpisode> stored = store.Get(absl::StrCat("#", id));
    if (!stored.ok()) return stored.status();
    const v1::EpisodeRecord& record = stored->record;
    const std::string name =
        absl::StrFormat("#%d %s", id, record.start().episode_id());
    const auto skip = [&](const std::string& why) {
      result.skipped.push_back(absl::StrCat(name, ": ", why));
    };
    if (record.truncated()) {
      skip("truncated (--store-max-episode-bytes)");
      continue;
    }
    if (record.steps_size() == 0 || record.identifications_size() == 0) {
      skip("no steps or no identification");
      continue;
    }
    if (!record.steps(0).observation().has_manipulation()) {
      skip("generic observations are not exported");
      continue;
    }
    const auto& classes = record.session().classes();
    if (classes.empty()) {
      skip("no model classes");
      continue;
    }
    if (info.classes_size() == 0) {
      for (const std::string& c : classes) info.add_classes(c);
    } else if (info.classes(0) != classes[0]) {
      skip(absl::StrFormat("its safe class %s is not the export's %s",
                           classes[0], info.classes(0)));
      continue;
    }
    const bool labelled = !stored->feedback.empty();
    const v1::Feedback label =
        labelled ? stored->feedback.back() : VerdictLabel(record);
    if (label.cause() == "UNKNOWN") {
      skip("served as UNKNOWN and not labelled");
      continue;
    }
    const StepLabels steps = LabelSteps(record, label);
    if (ClassIndex(info, steps.cause) < 0) info.add_classes(steps.cause);

    Episode& episode = result.dataset.episodes.emplace_back();
    v1::EpisodeInfo& e = episode.info;
    e.set_id(SafeId(record.start().episode_id(), id));
    const auto scenario = record.start().labels().find("scenario");
    e.set_scenario(scenario != record.start().labels().end() ? scenario->second
                                                             : "fleet");
    e.set_cause(steps.cause);
    const uint32_t n = static_cast<uint32_t>(record.steps_size());
    if (steps.cause != info.classes(0) && steps.onset_step < n) {
      e.set_onset_step(static_cast<int32_t>(steps.onset_step));
      e.set_onset_t(
          record.steps(static_cast<int>(steps.onset_step)).observation().t());
    }
    e.set_steps(n);
    std::vector<std::string> note = {
        absl::StrFormat("record #%d", id),
        absl::StrFormat("robot %s", record.start().robot_id()),
        absl::StrFormat("site %s", record.start().site()),
        labelled ? absl::StrFormat("labelled by %s", label.principal())
                 : absl::StrFormat("served verdict %s", label.cause())};
    if (!label.note().empty()) note.push_back(label.note());
    e.set_note(absl::StrJoin(note, "; "));
    for (uint32_t i = 0; i < n; ++i) {
      v1::EpisodeStep& step = episode.steps.emplace_back();
      *step.mutable_observation() =
          record.steps(static_cast<int>(i)).observation();
      step.set_label(i >= steps.onset_step ? steps.cause : info.classes(0));
    }
    Collect(record, &result.raw.emplace_back());
    result.labelled.push_back(labelled);
  }
  return result;
}

absl::Status WriteExport(const ExportResult& result, const std::string& dir) {
  if (absl::Status written = WriteDataset(result.dataset, dir); !written.ok()) {
    return written;
  }
  for (size_t i = 0; i < result.dataset.episodes.size(); ++i) {
    if (result.raw[i].empty()) continue;
    if (absl::Status written = WriteRawStream(
            RawStreamPath(dir, result.dataset.episodes[i].info.id()),
            result.raw[i]);
        !written.ok()) {
      return written;
    }
  }
  return absl::OkStatus();
}

}  // namespace wentwrong::store
