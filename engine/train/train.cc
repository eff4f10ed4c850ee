#include "engine/train/train.h"

#include <chrono>
#include <cstdio>
#include <set>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/features/encoder.h"
#include "engine/model/bundle_file.h"
#include "engine/model/clock.h"
#include "google/protobuf/io/coded_stream.h"
#include "google/protobuf/io/zero_copy_stream_impl_lite.h"

#ifndef WENTWRONG_VERSION
#define WENTWRONG_VERSION "unknown"
#endif

namespace wentwrong::train {
namespace {

absl::Status CheckIndices(const Dataset& dataset,
                          const std::vector<int>& episodes) {
  if (episodes.empty()) {
    return absl::InvalidArgumentError("no training episodes");
  }
  std::set<int> seen;
  for (int i : episodes) {
    if (i < 0 || i >= static_cast<int>(dataset.episodes.size())) {
      return absl::InvalidArgumentError(
          absl::StrCat("episode index ", i, " outside the data set's ",
                       dataset.episodes.size(), " episodes"));
    }
    if (!seen.insert(i).second) {
      return absl::InvalidArgumentError(absl::StrCat(
          "episode ", dataset.episodes[i].info.id(), " listed twice"));
    }
  }
  return absl::OkStatus();
}

// Labels of `episode` as indices into `classes`.
absl::StatusOr<Labels> MapLabels(const Episode& episode,
                                 const std::vector<std::string>& classes) {
  Labels y;
  y.reserve(episode.steps.size());
  for (size_t t = 0; t < episode.steps.size(); ++t) {
    const std::string& label = episode.steps[t].label();
    int index = -1;
    for (size_t c = 0; c < classes.size(); ++c) {
      if (classes[c] == label) index = static_cast<int>(c);
    }
    if (index < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("episode ", episode.info.id(), " step ", t, ": label \"",
                       label, "\" is not one of the model's classes"));
    }
    y.push_back(index);
  }
  return y;
}

absl::StatusOr<std::vector<LabelledSequence>> Encode(
    const FeatureEncoder& encoder, const Dataset& dataset,
    const std::vector<int>& episodes, const std::vector<std::string>& classes) {
  std::vector<LabelledSequence> out;
  out.reserve(episodes.size());
  for (int i : episodes) {
    const Episode& episode = dataset.episodes[i];
    absl::StatusOr<FeatureMatrix> x = EncodeEpisode(encoder, episode);
    if (!x.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "episode ", episode.info.id(), ": ", x.status().message()));
    }
    WW_ASSIGN_OR_RETURN(Labels y, MapLabels(episode, classes));
    out.push_back({episode.info.id(), std::move(*x), std::move(y)});
  }
  return out;
}

void HashBytes(const std::string& bytes, uint64_t* h) {
  for (unsigned char c : bytes) {
    *h ^= c;
    *h *= 0x100000001B3ull;
  }
}

std::string Deterministic(const google::protobuf::Message& m) {
  std::string out;
  google::protobuf::io::StringOutputStream stream(&out);
  google::protobuf::io::CodedOutputStream coded(&stream);
  coded.SetSerializationDeterministic(true);
  m.SerializeToCodedStream(&coded);
  coded.Trim();
  return out;
}

}  // namespace

std::string ToolVersion() {
  return absl::StrCat("wentwrong ", WENTWRONG_VERSION);
}

std::string HashEpisodes(const Dataset& dataset,
                         const std::vector<int>& episodes) {
  uint64_t h = 0xCBF29CE484222325ull;
  HashBytes(Deterministic(dataset.info), &h);
  for (int i : episodes) {
    if (i < 0 || i >= static_cast<int>(dataset.episodes.size())) continue;
    const Episode& e = dataset.episodes[i];
    HashBytes(Deterministic(e.info), &h);
    for (const v1::EpisodeStep& step : e.steps) {
      HashBytes(Deterministic(step), &h);
    }
  }
  char hex[17];
  std::snprintf(hex, sizeof(hex), "%016llx",
                static_cast<unsigned long long>(h));
  return absl::StrCat("fnv1a64:", hex);
}

absl::StatusOr<std::vector<LabelledSequence>> EncodeEpisodes(
    const v1::ModelBundle& bundle, const Dataset& dataset,
    const std::vector<int>& episodes) {
  for (int i : episodes) {
    if (i < 0 || i >= static_cast<int>(dataset.episodes.size())) {
      return absl::InvalidArgumentError(
          absl::StrCat("episode index ", i, " outside the data set's ",
                       dataset.episodes.size(), " episodes"));
    }
  }
  WW_ASSIGN_OR_RETURN(std::unique_ptr<FeatureEncoder> encoder,
                      FeatureEncoder::Create(bundle.schema()));
  const std::vector<std::string> classes(bundle.classes().begin(),
                                         bundle.classes().end());
  return Encode(*encoder, dataset, episodes, classes);
}

absl::StatusOr<TrainResult> TrainEngine(const Dataset& dataset,
                                        const std::vector<int>& train_episodes,
                                        const std::string& engine,
                                        const TrainOptions& options) {
  WW_ASSIGN_OR_RETURN(const EngineKind* kind, FindEngineKind(engine));
  WW_RETURN_IF_ERROR(CheckIndices(dataset, train_episodes));
  std::vector<const Episode*> train;
  for (int i : train_episodes) train.push_back(&dataset.episodes[i]);
  WW_ASSIGN_OR_RETURN(v1::FeatureSchema schema, FitSchema(dataset.info, train));
  WW_ASSIGN_OR_RETURN(std::unique_ptr<FeatureEncoder> encoder,
                      FeatureEncoder::Create(schema));
  TrainingSet set;
  set.classes.assign(dataset.info.classes().begin(),
                     dataset.info.classes().end());
  set.num_features = encoder->size();
  WW_ASSIGN_OR_RETURN(set.sequences,
                      Encode(*encoder, dataset, train_episodes, set.classes));

  const auto start = std::chrono::steady_clock::now();
  WW_ASSIGN_OR_RETURN(TrainResult result, kind->train(set, options));
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();

  v1::ModelBundle& b = result.bundle;
  b.set_format(model::kBundleFormat);
  b.set_engine(kind->name);
  b.clear_classes();
  for (const std::string& c : set.classes) b.add_classes(c);
  *b.mutable_schema() = schema;
  v1::Provenance* p = b.mutable_provenance();
  p->set_data_name(dataset.info.name());
  p->set_data_hash(HashEpisodes(dataset, train_episodes));
  p->set_train_episodes(static_cast<uint32_t>(train_episodes.size()));
  p->set_seed(options.seed);
  p->set_epochs(result.curve.empty() ? 0 : result.curve.back().epoch);
  p->set_train_seconds(seconds);
  p->set_created_at(model::FormatRfc3339(std::chrono::system_clock::now()));
  p->set_tool_version(ToolVersion());
  if (!result.curve.empty()) {
    (*p->mutable_metrics())["train_loss"] = result.curve.back().loss;
    (*p->mutable_metrics())["train_f1"] = result.curve.back().f1;
  }
  if (absl::Status valid = model::ValidateBundle(b); !valid.ok()) {
    return absl::InternalError(absl::StrCat(
        "engine ", kind->name, " made an invalid bundle: ", valid.message()));
  }
  return result;
}

}  // namespace wentwrong::train
