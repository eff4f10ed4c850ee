#include "clients/ros/core/episode_assembler.h"

#include <algorithm>
#include <cmath>
#include <tuple>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "google/protobuf/util/json_util.h"
#include "nlohmann/json.hpp"

namespace wentwrong::ros_bridge {
namespace {

absl::Status ParseJson(const std::string& body, google::protobuf::Message* m) {
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto status =
      google::protobuf::util::JsonStringToMessage(body, m, options);
  if (!status.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "not a ", m->GetTypeName(), ": ", std::string(status.message())));
  }
  return absl::OkStatus();
}

double Finite(double v) { return std::isfinite(v) ? v : NAN; }

}  // namespace

absl::StatusOr<double> ReadValue(const InputMapping& input,
                                 const RobotMessage& m) {
  double value = NAN;
  if (m.type == kJointStateType) {
    size_t index = 0;
    if (!input.joint.empty()) {
      index = m.names.size();
      for (size_t i = 0; i < m.names.size(); ++i) {
        if (m.names[i] == input.joint) index = i;
      }
      if (index == m.names.size()) {
        return absl::InvalidArgumentError(
            absl::StrCat("no joint \"", input.joint,
                         "\" (joints: ", absl::StrJoin(m.names, ", "), ")"));
      }
    }
    const bool effort = input.feed == Feed::kGripperForce;
    const std::vector<double>& values = effort ? m.effort : m.position;
    if (index >= values.size()) {
      return absl::InvalidArgumentError(
          absl::StrCat(effort ? "effort" : "position", " has ", values.size(),
                       " values, no value for joint ", index));
    }
    value = values[index];
  } else if (m.type == kWrenchStampedType) {
    const auto& f = m.vec;
    value = input.component == "x"   ? f[0]
            : input.component == "y" ? f[1]
            : input.component == "z"
                ? f[2]
                : std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
  } else if (m.type == kRangeType || m.type == kLaserScanType) {
    double range = m.range;
    if (m.type == kLaserScanType) {
      if (m.ranges.empty()) {
        return absl::InvalidArgumentError("ranges is empty");
      }
      const size_t beam = input.beam < 0 ? m.ranges.size() / 2
                                         : static_cast<size_t>(input.beam);
      if (beam >= m.ranges.size()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "beam ", beam, " is past the ", m.ranges.size(), " ranges"));
      }
      range = m.ranges[beam];
    }
    // REP 117: +inf is no return (the sensor's maximum), -inf too close.
    if (std::isinf(range)) range = range > 0 ? m.max_range : m.min_range;
    value = range;
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("a ", m.type, " has no value to read"));
  }
  value = Finite(value);
  if (std::isnan(value)) {
    return absl::InvalidArgumentError("the value is not a finite number");
  }
  return input.scale * value + input.offset;
}

EpisodeAssembler::EpisodeAssembler(BridgeMapping mapping)
    : mapping_(std::move(mapping)) {
  finger_ = mapping_.Find(Feed::kFingerPosition);
  for (Feed feed : {Feed::kGripperForce, Feed::kGripperPosition}) {
    const InputMapping* input = mapping_.Find(feed);
    if (input != nullptr && finger_ != nullptr &&
        input->topic != finger_->topic) {
      parts_[input->topic].input = input;
    }
  }
}

v1::EpisodeRequest& EpisodeAssembler::Next(
    std::vector<v1::EpisodeRequest>* out) {
  out->emplace_back().set_seq(++seq_);
  return out->back();
}

absl::Status EpisodeAssembler::Handle(const RobotMessage& m,
                                      std::vector<v1::EpisodeRequest>* out) {
  const InputMapping* input = nullptr;
  for (const InputMapping& i : mapping_.inputs) {
    if (i.topic == m.topic) input = &i;
  }
  const bool fixed =
      m.topic == mapping_.episode_topic ||
      (!mapping_.plan_topic.empty() && m.topic == mapping_.plan_topic) ||
      (!mapping_.label_topic.empty() && m.topic == mapping_.label_topic);
  if (input == nullptr && !fixed) return absl::OkStatus();
  TopicStats& stats = stats_[m.topic];
  ++stats.received;
  if (m.type == kStringType && m.stamp_ns == 0) {
    // An envelope's time is its stamp (the receipt time is the clock's
    // when the message came, which may be before or after it).
    absl::StatusOr<Envelope> envelope = ParseEnvelope(m.text);
    if (envelope.ok() && envelope->stamp_ns.has_value()) {
      RobotMessage stamped = m;
      stamped.stamp_ns = *envelope->stamp_ns;
      return Route(input, stamped, out);
    }
  }
  return Route(input, m, out);
}

absl::Status EpisodeAssembler::Route(const InputMapping* input,
                                     const RobotMessage& m,
                                     std::vector<v1::EpisodeRequest>* out) {
  if (!in_episode_ && (input != nullptr || m.topic == mapping_.plan_topic)) {
    // Kept a little: the start may come after messages of its episode.
    Keep(m);
    return absl::OkStatus();
  }
  return Dispatch(input, m, out);
}

absl::Status EpisodeAssembler::Dispatch(const InputMapping* input,
                                        const RobotMessage& m,
                                        std::vector<v1::EpisodeRequest>* out) {
  TopicStats& stats = stats_[m.topic];
  absl::Status status;
  if (m.topic == mapping_.episode_topic) {
    status = HandleEpisode(m, out);
  } else if (m.topic == mapping_.plan_topic) {
    status = HandlePlan(m, out);
  } else if (m.topic == mapping_.label_topic) {
    status = HandleLabel(m);
  } else if (m.time_ns() < stats.newest_ns) {
    status = absl::InvalidArgumentError(
        absl::StrCat("stamped ", SecondsBetween(m.time_ns(), stats.newest_ns),
                     " s before the topic's previous message"));
  } else if (!in_episode_ || m.time_ns() < start_ns_) {
    ++stats.outside_episode;
    stats.newest_ns = m.time_ns();
    return absl::OkStatus();
  } else {
    status = HandleInput(*input, m, out);
  }
  if (!status.ok()) {
    ++stats.malformed;
    return absl::InvalidArgumentError(absl::StrCat(
        m.topic, " (", m.type, "): ", std::string(status.message())));
  }
  stats.newest_ns = std::max(stats.newest_ns, m.time_ns());
  return absl::OkStatus();
}

void EpisodeAssembler::Keep(const RobotMessage& m) {
  kept_bytes_ += m.text.size() + 64 * (m.names.size() + m.position.size() +
                                       m.ranges.size() + m.values.size() + 1);
  kept_.push_back(m);
  const int64_t window = ToNanos(std::max(mapping_.reorder_s, 0.5));
  while (!kept_.empty() && (kept_bytes_ > mapping_.max_kept_bytes ||
                            kept_.front().time_ns() < m.time_ns() - window)) {
    const RobotMessage& old = kept_.front();
    ++stats_[old.topic].outside_episode;
    kept_bytes_ -=
        old.text.size() + 64 * (old.names.size() + old.position.size() +
                                old.ranges.size() + old.values.size() + 1);
    kept_.pop_front();
  }
}

void EpisodeAssembler::ReplayKept(std::vector<v1::EpisodeRequest>* out) {
  std::deque<RobotMessage> kept;
  kept.swap(kept_);
  kept_bytes_ = 0;
  for (const RobotMessage& m : kept) {
    const InputMapping* input = nullptr;
    for (const InputMapping& i : mapping_.inputs) {
      if (i.topic == m.topic) input = &i;
    }
    // A malformed one was counted; the bridge has moved on from it.
    (void)Dispatch(input, m, out);
  }
}

absl::Status EpisodeAssembler::HandleEpisode(
    const RobotMessage& m, std::vector<v1::EpisodeRequest>* out) {
  absl::StatusOr<Envelope> envelope = ParseEnvelope(m.text);
  if (!envelope.ok()) return envelope.status();
  const int64_t at = envelope->stamp_ns.value_or(m.receipt_ns);
  if (envelope->kind == "end") {
    if (!in_episode_) return absl::InvalidArgumentError("end without a start");
    End(out);
    return absl::OkStatus();
  }
  if (envelope->kind != "start") {
    return absl::InvalidArgumentError(absl::StrCat(
        "\"", envelope->kind, "\" on the episode topic (want start or end)"));
  }
  v1::Start start;
  absl::Status parsed = ParseJson(envelope->body, &start);
  if (!parsed.ok()) return parsed;
  if (start.episode_id().empty()) {
    return absl::InvalidArgumentError("start.episodeId is empty");
  }
  if (in_episode_) End(out);
  in_episode_ = true;
  episode_id_ = start.episode_id();
  start_ns_ = at;
  seq_ = 0;
  newest_ns_ = at;
  released_ns_ = at;
  late_ = 0;
  *Next(out).mutable_start() = std::move(start);
  ReplayKept(out);
  return absl::OkStatus();
}

absl::Status EpisodeAssembler::HandlePlan(
    const RobotMessage& m, std::vector<v1::EpisodeRequest>* out) {
  absl::StatusOr<Envelope> envelope = ParseEnvelope(m.text);
  if (!envelope.ok()) return envelope.status();
  if (envelope->kind != "plan") {
    return absl::InvalidArgumentError(
        absl::StrCat("\"", envelope->kind, "\" on the plan topic (want plan)"));
  }
  v1::PlanEvent event;
  absl::Status parsed = ParseJson(envelope->body, &event);
  if (!parsed.ok()) return parsed;
  const int64_t at = envelope->stamp_ns.value_or(m.receipt_ns);
  if (!in_episode_ || at < start_ns_) {
    ++stats_[m.topic].outside_episode;
    return absl::OkStatus();
  }
  stats_[m.topic].newest_ns = std::max(stats_[m.topic].newest_ns, at);
  event.set_t(EpisodeTime(at));
  v1::EpisodeRequest request;
  *request.mutable_plan() = std::move(event);
  Hold(at, std::move(request), out);
  return absl::OkStatus();
}

absl::Status EpisodeAssembler::HandleLabel(const RobotMessage& m) {
  absl::StatusOr<Envelope> envelope = ParseEnvelope(m.text);
  if (!envelope.ok()) return envelope.status();
  if (envelope->kind != "label") {
    return absl::InvalidArgumentError(absl::StrCat(
        "\"", envelope->kind, "\" on the label topic (want label)"));
  }
  const nlohmann::json body = nlohmann::json::parse(envelope->body);
  EpisodeLabel label;
  if (!body.contains("episode_id") || !body["episode_id"].is_string() ||
      !body.contains("cause") || !body["cause"].is_string()) {
    return absl::InvalidArgumentError(
        "label: episode_id and cause (strings) are required");
  }
  label.episode_id = body["episode_id"].get<std::string>();
  label.cause = body["cause"].get<std::string>();
  if (body.contains("scenario")) {
    if (!body["scenario"].is_string()) {
      return absl::InvalidArgumentError("label.scenario: not a string");
    }
    label.scenario = body["scenario"].get<std::string>();
  }
  if (body.contains("onset_t")) {
    if (!body["onset_t"].is_number()) {
      return absl::InvalidArgumentError("label.onset_t: not a number");
    }
    label.onset_t = body["onset_t"].get<double>();
  }
  labels_.push_back(std::move(label));
  return absl::OkStatus();
}

absl::Status EpisodeAssembler::HandleInput(
    const InputMapping& input, const RobotMessage& m,
    std::vector<v1::EpisodeRequest>* out) {
  switch (input.feed) {
    case Feed::kFingerPosition:
    case Feed::kGripperForce:
    case Feed::kGripperPosition:
      return HandleGripper(m, out);
    case Feed::kLaser: {
      absl::StatusOr<double> value = ReadValue(input, m);
      if (!value.ok()) return value.status();
      v1::EpisodeRequest request;
      v1::RawSample* raw = request.mutable_raw();
      raw->set_t(EpisodeTime(m.time_ns()));
      raw->mutable_laser()->set_distance_m(*value);
      Hold(m.time_ns(), std::move(request), out);
      return absl::OkStatus();
    }
    case Feed::kAudio:
    case Feed::kObjects:
    case Feed::kObservation: {
      absl::StatusOr<Envelope> envelope = ParseEnvelope(m.text);
      if (!envelope.ok()) return envelope.status();
      const char* want = input.feed == Feed::kAudio     ? "audio"
                         : input.feed == Feed::kObjects ? "objects"
                                                        : "observation";
      if (envelope->kind != want) {
        return absl::InvalidArgumentError(
            absl::StrCat("\"", envelope->kind, "\" on a ", want,
                         " topic (want ", want, ")"));
      }
      const int64_t at = envelope->stamp_ns.value_or(m.receipt_ns);
      const double t = EpisodeTime(at);
      v1::EpisodeRequest request;
      absl::Status parsed;
      if (input.feed == Feed::kObservation) {
        parsed = ParseJson(envelope->body, request.mutable_observation());
        request.mutable_observation()->set_t(t);
      } else {
        v1::RawSample* raw = request.mutable_raw();
        raw->set_t(t);
        parsed = input.feed == Feed::kAudio
                     ? ParseJson(envelope->body, raw->mutable_audio())
                     : ParseJson(envelope->body, raw->mutable_objects());
      }
      if (!parsed.ok()) return parsed;
      Hold(at, std::move(request), out);
      return absl::OkStatus();
    }
    case Feed::kGeneric: {
      if (m.values.size() != input.columns.size()) {
        return absl::InvalidArgumentError(
            absl::StrCat("data has ", m.values.size(), " values, the mapping ",
                         input.columns.size(), " columns"));
      }
      v1::EpisodeRequest request;
      v1::Observation* observation = request.mutable_observation();
      observation->set_t(EpisodeTime(m.time_ns()));
      auto& numeric = *observation->mutable_generic()->mutable_numeric();
      for (size_t i = 0; i < m.values.size(); ++i) {
        if (!std::isfinite(m.values[i])) {
          return absl::InvalidArgumentError(absl::StrCat(
              "data[", i, "] (", input.columns[i], ") is not finite"));
        }
        numeric[input.columns[i]] = input.scale * m.values[i] + input.offset;
      }
      Hold(m.time_ns(), std::move(request), out);
      return absl::OkStatus();
    }
  }
  return absl::OkStatus();
}

absl::Status EpisodeAssembler::HandleGripper(
    const RobotMessage& m, std::vector<v1::EpisodeRequest>* out) {
  auto part = parts_.find(m.topic);
  if (part != parts_.end()) {
    std::array<double, 3> value = m.vec;
    if (part->second.input->feed == Feed::kGripperForce) {
      absl::StatusOr<double> force = ReadValue(*part->second.input, m);
      if (!force.ok()) return force.status();
      value = {*force, 0, 0};
    } else {
      for (double& v : value) {
        if (!std::isfinite(v)) {
          return absl::InvalidArgumentError("the position is not finite");
        }
        v = part->second.input->scale * v + part->second.input->offset;
      }
    }
    Part& p = part->second;
    p.history.emplace_back(m.time_ns(), value);
    if (p.history.size() > mapping_.max_part_history) p.history.pop_front();
    p.newest_ns = m.time_ns();
    ReleaseReadings(false, out);
    return absl::OkStatus();
  }
  // The finger topic (possibly with the force on it too).
  absl::StatusOr<double> finger = ReadValue(*finger_, m);
  if (!finger.ok()) return finger.status();
  PendingReading reading{m.time_ns(), *finger, std::nullopt};
  const InputMapping* force = mapping_.Find(Feed::kGripperForce);
  if (force != nullptr && force->topic == finger_->topic) {
    absl::StatusOr<double> value = ReadValue(*force, m);
    if (!value.ok()) return value.status();
    reading.force = *value;
  }
  pending_.push_back(reading);
  newest_finger_ns_ = m.time_ns();
  ReleaseReadings(pending_.size() > mapping_.max_pending_readings, out);
  return absl::OkStatus();
}

void EpisodeAssembler::ReleaseReadings(bool all,
                                       std::vector<v1::EpisodeRequest>* out) {
  const int64_t wait_ns = ToNanos(mapping_.gripper_wait_s);
  while (!pending_.empty()) {
    const PendingReading& r = pending_.front();
    bool ready = all || newest_finger_ns_ - r.stamp_ns > wait_ns;
    if (!ready) {
      ready = true;
      for (const auto& [topic, p] : parts_) ready &= p.newest_ns >= r.stamp_ns;
    }
    if (!ready) return;
    v1::EpisodeRequest request;
    v1::RawSample* raw = request.mutable_raw();
    raw->set_t(EpisodeTime(r.stamp_ns));
    v1::GripperReading* g = raw->mutable_gripper();
    g->set_finger_position(r.finger);
    if (r.force.has_value()) g->set_force_n(*r.force);
    for (const auto& [topic, p] : parts_) {
      // The latest value stamped at or before the reading.
      const std::array<double, 3>* value = nullptr;
      for (const auto& [ns, v] : p.history) {
        if (ns <= r.stamp_ns) value = &v;
      }
      if (value == nullptr) continue;
      if (p.input->feed == Feed::kGripperForce) {
        g->set_force_n((*value)[0]);
      } else {
        g->mutable_position()->set_x((*value)[0]);
        g->mutable_position()->set_y((*value)[1]);
        g->mutable_position()->set_z((*value)[2]);
      }
    }
    const int64_t at = r.stamp_ns;
    pending_.pop_front();
    Hold(at, std::move(request), out);
  }
}

int EpisodeAssembler::Rank(const v1::EpisodeRequest& r) {
  // RawEpisodeRequests' order at one time: plan events, then audio,
  // gripper, laser and detections (the simulator's), then observations.
  if (r.has_plan()) return 0;
  if (r.has_raw()) {
    switch (r.raw().kind_case()) {
      case v1::RawSample::kAudio:
        return 1;
      case v1::RawSample::kGripper:
        return 2;
      case v1::RawSample::kLaser:
        return 3;
      default:
        return 4;
    }
  }
  return 5;
}

void EpisodeAssembler::Hold(int64_t ns, v1::EpisodeRequest request,
                            std::vector<v1::EpisodeRequest>* out) {
  newest_ns_ = std::max(newest_ns_, ns);
  if (ns < released_ns_) ++late_;  // it cannot go before what went
  Held held{ns, Rank(request), arrival_++, std::move(request)};
  auto at = std::upper_bound(held_.begin(), held_.end(), held,
                             [](const Held& a, const Held& b) {
                               return std::tie(a.ns, a.rank, a.arrival) <
                                      std::tie(b.ns, b.rank, b.arrival);
                             });
  held_.insert(at, std::move(held));
  Release(false, out);
}

void EpisodeAssembler::Release(bool all, std::vector<v1::EpisodeRequest>* out) {
  const int64_t until = newest_ns_ - ToNanos(mapping_.reorder_s);
  size_t n = 0;
  while (n < held_.size() && (all || held_[n].ns <= until ||
                              held_.size() - n > mapping_.max_held_requests)) {
    ++n;
  }
  for (size_t i = 0; i < n; ++i) {
    released_ns_ = std::max(released_ns_, held_[i].ns);
    held_[i].request.set_seq(++seq_);
    out->push_back(std::move(held_[i].request));
  }
  held_.erase(held_.begin(), held_.begin() + static_cast<ptrdiff_t>(n));
}

void EpisodeAssembler::End(std::vector<v1::EpisodeRequest>* out) {
  ReleaseReadings(true, out);
  Release(true, out);
  Next(out).mutable_end();
  in_episode_ = false;
  for (auto& [topic, p] : parts_) {
    p.history.clear();
    p.newest_ns = -1;
  }
  newest_finger_ns_ = -1;
}

bool EpisodeAssembler::EndNow(std::vector<v1::EpisodeRequest>* out) {
  if (!in_episode_) return false;
  End(out);
  return true;
}

}  // namespace wentwrong::ros_bridge
