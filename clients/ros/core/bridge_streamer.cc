#include "clients/ros/core/bridge_streamer.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "google/protobuf/util/json_util.h"
#include "nlohmann/json.hpp"

namespace wentwrong::ros_bridge {
namespace {

using Json = nlohmann::json;

std::string ProtoJson(const google::protobuf::Message& message) {
  std::string text;
  google::protobuf::util::JsonPrintOptions options;
  (void)google::protobuf::util::MessageToJsonString(message, &text, options);
  return text;
}

// A JSON object {"episode_id": id, key: <message's JSON>}.
std::string Wrapped(const std::string& episode_id, const std::string& key,
                    const google::protobuf::Message& message) {
  return absl::StrCat(
      "{\"episode_id\":",
      Json(episode_id).dump(-1, ' ', false, Json::error_handler_t::replace),
      ",\"", key, "\":", ProtoJson(message), "}");
}

std::string Dump(const Json& json) {
  return json.dump(-1, ' ', false, Json::error_handler_t::replace);
}

double Seconds(BridgeStreamer::Clock::duration d) {
  return std::chrono::duration<double>(d).count();
}

}  // namespace

absl::Status ValidateStreamerOptions(const StreamerOptions& o) {
  if (!(o.stale_after_s > 0)) {
    return absl::InvalidArgumentError("stale_after: must be > 0 s");
  }
  if (!(o.idle_end_s > 0)) {
    return absl::InvalidArgumentError("idle_end: must be > 0 s");
  }
  if (o.max_finishing == 0) {
    return absl::InvalidArgumentError("max_finishing: must be > 0");
  }
  return absl::OkStatus();
}

BridgeStreamer::BridgeStreamer(BridgeMapping mapping, StreamerOptions options,
                               Publish publish, Log log)
    : assembler_(std::move(mapping)),
      options_(std::move(options)),
      publish_(std::move(publish)),
      log_(std::move(log)) {
  if (!options_.requests_log.empty()) {
    requests_log_ = std::fopen(options_.requests_log.c_str(), "w");
    if (requests_log_ == nullptr) {
      log_(true, absl::StrCat("cannot write ", options_.requests_log,
                              "; requests are not logged"));
    }
  }
}

BridgeStreamer::~BridgeStreamer() {
  Shutdown(0);
  if (requests_log_ != nullptr) std::fclose(requests_log_);
}

BridgeStreamer::Counters BridgeStreamer::counters() const {
  std::lock_guard<std::mutex> lock(mu_);
  return counters_;
}

void BridgeStreamer::Status(const std::string& json) {
  publish_(kStatusChannel, json);
}

void BridgeStreamer::Handle(const RobotMessage& message,
                            Clock::time_point now) {
  std::vector<v1::EpisodeRequest> requests;
  const bool was_running = assembler_.in_episode();
  absl::Status handled = assembler_.Handle(message, &requests);
  if (!handled.ok()) {
    uint64_t count = 0;
    {
      std::lock_guard<std::mutex> lock(mu_);
      ++counters_.malformed;
    }
    auto stats = assembler_.stats().find(message.topic);
    if (stats != assembler_.stats().end()) count = stats->second.malformed;
    if (count <= 10 || count % 100 == 0) {
      log_(true, absl::StrCat("malformed message #", count, " on ",
                              std::string(handled.message())));
      Status(Dump({{"event", "malformed"},
                   {"topic", message.topic},
                   {"type", message.type},
                   {"count", count},
                   {"message", std::string(handled.message())}}));
    }
  }
  if (assembler_.stats().count(message.topic)) {
    last_seen_[message.topic] = now;
    if (reported_stale_[message.topic]) {
      reported_stale_[message.topic] = false;
      log_(false, absl::StrCat(message.topic, " publishes again"));
    }
  }
  if (!was_running && assembler_.in_episode()) episode_began_ = now;
  Send(requests);
}

void BridgeStreamer::Send(const std::vector<v1::EpisodeRequest>& requests) {
  for (const v1::EpisodeRequest& request : requests) {
    if (requests_log_ != nullptr) {
      const std::string line =
          Wrapped(assembler_.episode_id(), "request", request);
      std::fprintf(requests_log_, "%s\n", line.c_str());
      std::fflush(requests_log_);
    }
    if (request.has_start()) {
      if (running_ != nullptr) StartFinishing();
      Open(request);
      continue;
    }
    if (running_ == nullptr) continue;  // its stream could not be opened
    if (running_->stream != nullptr) {
      absl::Status sent = running_->stream->Send(request);
      if (sent.ok()) {
        std::lock_guard<std::mutex> lock(mu_);
        ++counters_.requests_sent;
      }
    }
    if (request.has_end()) StartFinishing();
  }
}

void BridgeStreamer::Open(const v1::EpisodeRequest& start) {
  // A bounded number of episodes finish at once: wait for the oldest.
  while (finishing_.size() >= options_.max_finishing) {
    if (finishing_.front()->finisher.joinable()) {
      finishing_.front()->finisher.join();
    }
    ReportFinished(false);
  }
  auto episode = std::make_unique<Episode>();
  episode->id = start.start().episode_id();
  episode->done = std::make_shared<bool>(false);
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++counters_.episodes_started;
  }
  const std::string id = episode->id;
  absl::StatusOr<std::unique_ptr<client::ResilientStream>> stream =
      client::ResilientStream::Open(
          options_.retry,
          [this, id](const v1::EpisodeResponse& answer, int /*attempt*/) {
            OnAnswer(id, answer);
          });
  if (!stream.ok()) {
    log_(true, absl::StrCat("episode ", id,
                            ": cannot stream: ", stream.status().ToString()));
    episode->result.status =
        grpc::Status(static_cast<grpc::StatusCode>(stream.status().code()),
                     std::string(stream.status().message()));
  } else {
    episode->stream = *std::move(stream);
    (void)episode->stream->Send(start);
    std::lock_guard<std::mutex> lock(mu_);
    ++counters_.requests_sent;
  }
  log_(false, absl::StrCat("episode ", id, " started"));
  Status(Dump({{"event", "episode_started"}, {"episode_id", id}}));
  last_seen_.clear();
  reported_stale_.clear();
  running_ = std::move(episode);
}

void BridgeStreamer::OnAnswer(const std::string& episode_id,
                              const v1::EpisodeResponse& answer) {
  switch (answer.kind_case()) {
    case v1::EpisodeResponse::kStep:
      if (options_.publish_steps) {
        publish_(kStepChannel, Wrapped(episode_id, "step", answer.step()));
      }
      break;
    case v1::EpisodeResponse::kIdentification:
      publish_(kIdentificationChannel,
               Wrapped(episode_id, "identification", answer.identification()));
      break;
    case v1::EpisodeResponse::kError: {
      Json report = {{"event", "request_error"},
                     {"episode_id", episode_id},
                     {"seq", answer.seq()},
                     {"field", answer.error().field()},
                     {"message", answer.error().message()}};
      log_(true,
           absl::StrCat("episode ", episode_id, ": request ", answer.seq(),
                        " refused: ", answer.error().field(), ": ",
                        answer.error().message()));
      Status(Dump(report));
      break;
    }
    case v1::EpisodeResponse::kSession:
    case v1::EpisodeResponse::KIND_NOT_SET:
      break;
  }
}

void BridgeStreamer::StartFinishing() {
  std::unique_ptr<Episode> episode = std::move(running_);
  Json topics = Json::object();
  for (const auto& [topic, stats] : assembler_.stats()) {
    topics[topic] = {{"received", stats.received},
                     {"malformed", stats.malformed},
                     {"outside_episode", stats.outside_episode}};
  }
  episode->topics = Dump(topics);
  episode->late = assembler_.late();
  if (episode->stream != nullptr) {
    Episode* e = episode.get();
    e->finisher = std::thread([this, e] {
      client::ResilientStream::Result result = e->stream->Finish();
      std::lock_guard<std::mutex> lock(mu_);
      e->result = std::move(result);
      *e->done = true;
    });
  } else {
    *episode->done = true;
  }
  finishing_.push_back(std::move(episode));
}

void BridgeStreamer::ReportFinished(bool wait) {
  for (auto it = finishing_.begin(); it != finishing_.end();) {
    Episode& e = **it;
    bool done;
    {
      std::lock_guard<std::mutex> lock(mu_);
      done = *e.done;
    }
    if (!done && !wait) {
      ++it;
      continue;
    }
    if (e.finisher.joinable()) e.finisher.join();
    const grpc::Status& status = e.result.status;
    {
      std::lock_guard<std::mutex> lock(mu_);
      ++(status.ok() ? counters_.episodes_finished : counters_.episodes_failed);
    }
    Json report = {{"event", "episode_ended"},
                   {"episode_id", e.id},
                   {"ok", status.ok()},
                   {"code", static_cast<int>(status.error_code())},
                   {"message", status.error_message()},
                   {"attempts", e.result.attempts.size()},
                   {"answers", e.result.answers}};
    Json targets = Json::array();
    for (const client::StreamAttempt& a : e.result.attempts) {
      targets.push_back(a.target);
    }
    report["targets"] = targets;
    report["late"] = e.late;
    report["topics"] = Json::parse(e.topics, nullptr, false);
    log_(!status.ok(),
         absl::StrCat("episode ", e.id,
                      " ended: ", status.ok() ? "OK" : status.error_message(),
                      " (", e.result.attempts.size(), " stream(s), ",
                      e.result.answers, " answers)"));
    Status(Dump(report));
    it = finishing_.erase(it);
  }
}

void BridgeStreamer::Poll(Clock::time_point now) {
  if (assembler_.in_episode()) {
    Clock::time_point newest = episode_began_;
    for (const InputMapping& input : assembler_.mapping().inputs) {
      auto seen = last_seen_.find(input.topic);
      const Clock::time_point last =
          seen != last_seen_.end() ? seen->second : episode_began_;
      newest = std::max(newest, last);
      if (Seconds(now - last) > options_.stale_after_s &&
          !reported_stale_[input.topic]) {
        reported_stale_[input.topic] = true;
        const double silent = Seconds(now - last);
        log_(true, absl::StrCat(input.topic, " (", FeedName(input.feed),
                                "): no message for ", silent, " s in episode ",
                                assembler_.episode_id()));
        Status(Dump({{"event", "stale_topic"},
                     {"topic", input.topic},
                     {"feeds", FeedName(input.feed)},
                     {"episode_id", assembler_.episode_id()},
                     {"silent_s", silent}}));
      }
    }
    if (Seconds(now - newest) > options_.idle_end_s) {
      const std::string id = assembler_.episode_id();
      std::vector<v1::EpisodeRequest> requests;
      assembler_.EndNow(&requests);
      log_(true, absl::StrCat("episode ", id, ": every topic silent for ",
                              options_.idle_end_s, " s; ending it (idle_end)"));
      Status(Dump({{"event", "episode_idle_end"},
                   {"episode_id", id},
                   {"silent_s", Seconds(now - newest)}}));
      Send(requests);
    }
  }
  ReportFinished(false);
}

void BridgeStreamer::Shutdown(double timeout_s) {
  std::vector<v1::EpisodeRequest> requests;
  if (assembler_.EndNow(&requests)) Send(requests);
  if (running_ != nullptr) StartFinishing();
  const Clock::time_point until =
      Clock::now() + std::chrono::duration_cast<Clock::duration>(
                         std::chrono::duration<double>(timeout_s));
  for (auto& e : finishing_) {
    if (e->stream != nullptr && !e->stream->WaitUntilDone(until)) {
      e->stream->Cancel();
    }
  }
  ReportFinished(true);
}

}  // namespace wentwrong::ros_bridge
