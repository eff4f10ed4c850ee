#include "engine/data/validate.h"

#include <cmath>
#include <string>
#include "absl/strings/string_view.h"

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "engine/core/status_macros.h"
#include "engine/data/dataset.h"
#include "engine/data/json_lines.h"

namespace wentwrong {
namespace data_internal {
namespace {

absl::Status Invalid(const std::string& where, absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat(where, ": ", what));
}

absl::Status CheckFinite(double value, absl::string_view field,
                         const std::string& where) {
  if (std::isfinite(value)) return absl::OkStatus();
  return Invalid(where, absl::StrCat(field, " is ", value,
                                     "; every number must be finite"));
}

// Checks a vector's coordinates; the field name is built only on failure.
absl::Status CheckVec3(const v1::Vec3& v, absl::string_view prefix, int index,
                       absl::string_view field, const std::string& where) {
  const double values[] = {v.x(), v.y(), v.z()};
  constexpr const char* kAxes[] = {".x", ".y", ".z"};
  for (int k = 0; k < 3; ++k) {
    if (std::isfinite(values[k])) continue;
    return CheckFinite(
        values[k],
        absl::StrCat(prefix, "objects[", index, "].", field, kAxes[k]), where);
  }
  return absl::OkStatus();
}

absl::Status ValidateObject(const v1::ManipulationObservation& m, int i,
                            absl::string_view prefix,
                            const std::string& where) {
  const v1::ObjectBelief& object = m.objects(i);
  if (object.id().empty()) {
    return Invalid(where, absl::StrCat(prefix, "objects[", i, "].id is empty"));
  }
  if (!v1::Existence_IsValid(object.existence())) {
    return Invalid(where, absl::StrCat(prefix, "objects[", i, "].existence ",
                                       static_cast<int>(object.existence()),
                                       " is not defined"));
  }
  WW_RETURN_IF_ERROR(
      CheckVec3(object.position(), prefix, i, "position", where));
  WW_RETURN_IF_ERROR(CheckVec3(object.offset(), prefix, i, "offset", where));
  for (int j = 0; j < i; ++j) {
    if (m.objects(j).id() == object.id()) {
      return Invalid(where,
                     absl::StrCat(prefix, "objects[", i, "].id \"", object.id(),
                                  "\" repeats objects[", j, "]"));
    }
  }
  return absl::OkStatus();
}

absl::Status ValidateManipulation(const v1::ManipulationObservation& m,
                                  const std::string& where) {
  constexpr absl::string_view kPrefix = "observation.manipulation.";
  const double scalars[] = {m.laser_distance_m(), m.finger_position(),
                            m.gripper_force()};
  constexpr const char* kScalars[] = {"laser_distance_m", "finger_position",
                                      "gripper_force"};
  for (int k = 0; k < 3; ++k) {
    if (std::isfinite(scalars[k])) continue;
    return CheckFinite(scalars[k], absl::StrCat(kPrefix, kScalars[k]), where);
  }
  if (!v1::GripperState_IsValid(m.gripper()) ||
      !v1::SoundClass_IsValid(m.sound()) ||
      !v1::ActionType_IsValid(m.action().type())) {
    return Invalid(where, absl::StrCat(kPrefix,
                                       "gripper, sound or action.type holds "
                                       "an undefined enum value"));
  }
  if (m.action().phase() > kMaxActionPhase) {
    return Invalid(where,
                   absl::StrCat(kPrefix, "action.phase is ", m.action().phase(),
                                "; phases are 0..", kMaxActionPhase));
  }
  for (int i = 0; i < m.objects_size(); ++i) {
    WW_RETURN_IF_ERROR(ValidateObject(m, i, kPrefix, where));
  }
  return absl::OkStatus();
}

absl::Status ValidateNumeric(const v1::DatasetInfo& info,
                             const v1::GenericObservation& g,
                             const std::string& where) {
  for (const std::string& name : info.numeric_names()) {
    const auto it = g.numeric().find(name);
    if (it == g.numeric().end()) {
      return Invalid(
          where, absl::StrCat("wrong feature count: numeric value \"", name,
                              "\" of dataset.json numeric_names is missing (",
                              g.numeric().size(), " given, ",
                              info.numeric_names_size(), " expected)"));
    }
    if (!std::isfinite(it->second)) {
      return CheckFinite(
          it->second,
          absl::StrCat("observation.generic.numeric[\"", name, "\"]"), where);
    }
  }
  if (static_cast<int>(g.numeric().size()) == info.numeric_names_size()) {
    return absl::OkStatus();
  }
  for (const auto& [name, value] : g.numeric()) {
    bool known = false;
    for (const std::string& n : info.numeric_names()) known |= (n == name);
    if (!known) {
      return Invalid(where,
                     absl::StrCat("wrong feature count: numeric value \"", name,
                                  "\" is not in dataset.json numeric_names (",
                                  g.numeric().size(), " given, ",
                                  info.numeric_names_size(), " expected)"));
    }
  }
  return absl::OkStatus();
}

absl::Status ValidateCategorical(const v1::DatasetInfo& info,
                                 const v1::GenericObservation& g,
                                 const std::string& where) {
  for (const v1::CategoricalColumn& column : info.categorical()) {
    const auto it = g.categorical().find(column.name());
    if (it == g.categorical().end()) {
      return Invalid(where, absl::StrCat("categorical value \"", column.name(),
                                         "\" is missing"));
    }
    bool declared = false;
    for (const std::string& v : column.values()) declared |= (v == it->second);
    if (!declared) {
      return Invalid(
          where,
          absl::StrCat("categorical \"", column.name(), "\" is \"", it->second,
                       "\", not a value dataset.json declares (",
                       absl::StrJoin(column.values(), ", "), ")"));
    }
  }
  if (static_cast<int>(g.categorical().size()) == info.categorical_size()) {
    return absl::OkStatus();
  }
  for (const auto& [name, value] : g.categorical()) {
    bool known = false;
    for (const auto& c : info.categorical()) known |= (c.name() == name);
    if (!known) {
      return Invalid(where, absl::StrCat("categorical value \"", name,
                                         "\" is not a column of dataset.json"));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidateEpisodeInfo(const v1::DatasetInfo& info,
                                 const v1::EpisodeInfo& episode,
                                 const std::string& where) {
  if (!IsSafeFileName(episode.id())) {
    return Invalid(where,
                   absl::StrCat("id \"", episode.id(),
                                "\" is not a safe file name (1..", kMaxIdBytes,
                                " of [A-Za-z0-9_.-], not starting with '.')"));
  }
  if (ClassIndex(info, episode.cause()) < 0) {
    return Invalid(where,
                   absl::StrCat("cause \"", episode.cause(),
                                "\" is not in the class set (",
                                absl::StrJoin(info.classes(), ", "), ")"));
  }
  if (episode.has_onset_t()) {
    WW_RETURN_IF_ERROR(CheckFinite(episode.onset_t(), "onset_t", where));
  }
  if (episode.has_onset_step() && episode.onset_step() < 0) {
    return Invalid(where, "onset_step is negative");
  }
  if (episode.has_cause_step() && episode.cause_step() < 0) {
    return Invalid(where, "cause_step is negative");
  }
  return absl::OkStatus();
}

absl::Status ValidateStepCount(const v1::EpisodeInfo& episode, size_t steps,
                               const std::string& where) {
  if (steps == 0) return Invalid(where, "empty episode: it has no steps");
  if (episode.steps() != steps) {
    return Invalid(where,
                   absl::StrCat("steps is ", episode.steps(),
                                " but the episode has ", steps, " steps"));
  }
  if (episode.has_onset_step() &&
      static_cast<size_t>(episode.onset_step()) >= steps) {
    return Invalid(where, absl::StrCat("onset_step ", episode.onset_step(),
                                       " is past the last step"));
  }
  if (episode.has_cause_step() &&
      static_cast<size_t>(episode.cause_step()) >= steps) {
    return Invalid(where, absl::StrCat("cause_step ", episode.cause_step(),
                                       " is past the last step"));
  }
  return absl::OkStatus();
}

absl::Status ValidateStep(const v1::DatasetInfo& info,
                          const v1::EpisodeStep& step,
                          std::optional<double> previous_t,
                          const std::string& where) {
  if (ClassIndex(info, step.label()) < 0) {
    return Invalid(
        where,
        absl::StrCat("label \"", step.label(), "\" is not in the class set (",
                     absl::StrJoin(info.classes(), ", "), ")"));
  }
  const v1::Observation& obs = step.observation();
  WW_RETURN_IF_ERROR(CheckFinite(obs.t(), "observation.t", where));
  if (previous_t.has_value() && !(obs.t() > *previous_t)) {
    return Invalid(where, absl::StrCat("observation.t ", obs.t(),
                                       " does not increase (previous step: ",
                                       *previous_t, ")"));
  }
  if (info.observation_kind() == kManipulationKind) {
    if (!obs.has_manipulation()) {
      return Invalid(where,
                     "observation.manipulation is missing (the data "
                     "set's observation_kind is manipulation)");
    }
    return ValidateManipulation(obs.manipulation(), where);
  }
  if (!obs.has_generic()) {
    return Invalid(where,
                   "observation.generic is missing (the data set's "
                   "observation_kind is generic)");
  }
  WW_RETURN_IF_ERROR(ValidateNumeric(info, obs.generic(), where));
  return ValidateCategorical(info, obs.generic(), where);
}

}  // namespace data_internal

int ClassIndex(const v1::DatasetInfo& info, const std::string& label) {
  for (int i = 0; i < info.classes_size(); ++i) {
    if (info.classes(i) == label) return i;
  }
  return -1;
}

namespace {

absl::Status CheckUnique(
    const google::protobuf::RepeatedPtrField<std::string>& names,
    absl::string_view field) {
  absl::flat_hash_set<absl::string_view> seen;
  for (const std::string& name : names) {
    if (name.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("dataset.json: ", field, " holds an empty name"));
    }
    if (!seen.insert(name).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("dataset.json: ", field, " holds \"", name, "\" twice"));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidateDatasetInfo(const v1::DatasetInfo& info) {
  if (info.classes().empty()) {
    return absl::InvalidArgumentError(
        "dataset.json: classes is empty (the first class is the safe one)");
  }
  WW_RETURN_IF_ERROR(CheckUnique(info.classes(), "classes"));
  if (info.observation_kind() == kManipulationKind) return absl::OkStatus();
  if (info.observation_kind() != kGenericKind) {
    return absl::InvalidArgumentError(absl::StrCat(
        "dataset.json: observation_kind is \"", info.observation_kind(),
        "\"; expected \"", kManipulationKind, "\" or \"", kGenericKind, "\""));
  }
  if (info.numeric_names().empty() && info.categorical().empty()) {
    return absl::InvalidArgumentError(
        "dataset.json: a generic data set needs numeric_names or categorical");
  }
  WW_RETURN_IF_ERROR(CheckUnique(info.numeric_names(), "numeric_names"));
  google::protobuf::RepeatedPtrField<std::string> columns;
  for (const v1::CategoricalColumn& column : info.categorical()) {
    *columns.Add() = column.name();
    WW_RETURN_IF_ERROR(CheckUnique(
        column.values(),
        absl::StrCat("categorical \"", column.name(), "\" values")));
  }
  for (const std::string& name : info.numeric_names()) *columns.Add() = name;
  return CheckUnique(columns, "numeric_names and categorical names");
}

absl::Status ValidateEpisode(const v1::DatasetInfo& info,
                             const Episode& episode, const std::string& where) {
  WW_RETURN_IF_ERROR(
      data_internal::ValidateEpisodeInfo(info, episode.info, where));
  WW_RETURN_IF_ERROR(data_internal::ValidateStepCount(
      episode.info, episode.steps.size(), where));
  std::optional<double> previous_t;
  for (size_t i = 0; i < episode.steps.size(); ++i) {
    WW_RETURN_IF_ERROR(data_internal::ValidateStep(
        info, episode.steps[i], previous_t, absl::StrCat(where, ": step ", i)));
    previous_t = episode.steps[i].observation().t();
  }
  return absl::OkStatus();
}

}  // namespace wentwrong
