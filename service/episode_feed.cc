#include "service/episode_feed.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <utility>

#include "absl/strings/str_format.h"
#include "engine/core/quote.h"
#include "google/protobuf/util/json_util.h"
#include "nlohmann/json.hpp"

namespace wentwrong::service {
namespace {

using Json = nlohmann::ordered_json;

int64_t NowUnixMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// An enum value's name without its prefix: "SOUND_CLASS_DROP" -> "DROP".
std::string Short(const std::string& name, const std::string& prefix) {
  return name.rfind(prefix, 0) == 0 ? name.substr(prefix.size()) : name;
}

FeedEvent Event(const char* type, const Json& data) {
  return FeedEvent{type, std::make_shared<const std::string>(data.dump())};
}

// Most generic values a step event carries: a client may send any number
// of names the model does not read, and each watcher queues the event, so
// it is cut here (the first names in order; "numericOmitted" counts the
// rest).
constexpr size_t kMaxFeedValues = 64;

// The step event's data: what the paper's figure plots for one step.
Json StepJson(const v1::Observation& observation, const v1::StepResult& step) {
  Json json = {{"step", step.step()}, {"t", step.t()}};
  if (observation.has_manipulation()) {
    const v1::ManipulationObservation& m = observation.manipulation();
    json["force"] = m.gripper_force();
    json["finger"] = m.finger_position();
    json["gripper"] =
        Short(v1::GripperState_Name(m.gripper()), "GRIPPER_STATE_");
    json["sound"] = Short(v1::SoundClass_Name(m.sound()), "SOUND_CLASS_");
    json["laser"] = m.laser_distance_m();
    Json objects = Json::array();
    for (const v1::ObjectBelief& object : m.objects()) {
      objects.push_back(
          {{"id", object.id()},
           {"existence",
            Short(v1::Existence_Name(object.existence()), "EXISTENCE_")}});
    }
    json["objects"] = std::move(objects);
    json["action"] = {
        {"type", Short(v1::ActionType_Name(m.action().type()), "ACTION_TYPE_")},
        {"phase", m.action().phase()}};
  } else if (observation.has_generic()) {
    // In name order, so that the values kept do not depend on the map's.
    std::map<std::string, double> sorted(
        observation.generic().numeric().begin(),
        observation.generic().numeric().end());
    Json numeric = Json::object();
    for (const auto& [name, value] : sorted) {
      if (numeric.size() >= kMaxFeedValues) break;
      numeric[name] = value;
    }
    if (sorted.size() > kMaxFeedValues) {
      json["numericOmitted"] = sorted.size() - kMaxFeedValues;
    }
    json["numeric"] = std::move(numeric);
  }
  Json engines = Json::array();
  for (const v1::EngineStep& engine : step.engines()) {
    // Six decimals: a float printed as a double would carry noise digits.
    Json p = Json::array();
    for (const float value : engine.probabilities()) {
      p.push_back(std::round(static_cast<double>(value) * 1e6) / 1e6);
    }
    engines.push_back({{"engine", engine.engine()}, {"p", std::move(p)}});
  }
  json["engines"] = std::move(engines);
  json["score"] = step.detector_score();
  json["detected"] = step.detected();
  return json;
}

// The consensus onset: that of the first engine that voted the cause.
const v1::EngineVerdict* OnsetVerdict(const v1::Identification& id) {
  for (const v1::EngineVerdict& verdict : id.verdicts()) {
    if (verdict.cause() == id.cause() && verdict.has_onset_t()) return &verdict;
  }
  return nullptr;
}

// The identification event's data: the Identification in protobuf's JSON
// mapping, plus the consensus onset.
Json IdentificationJson(const v1::Identification& id) {
  google::protobuf::util::JsonPrintOptions options;
  options.always_print_primitive_fields = true;
  std::string text;
  Json json;
  if (google::protobuf::util::MessageToJsonString(id, &text, options).ok()) {
    json = Json::parse(text, nullptr, /*allow_exceptions=*/false);
  }
  if (!json.is_object()) json = Json::object();
  const v1::EngineVerdict* onset = OnsetVerdict(id);
  json["onsetT"] = onset != nullptr ? Json(onset->onset_t()) : Json(nullptr);
  json["onsetStep"] =
      onset != nullptr ? Json(onset->onset_step()) : Json(nullptr);
  return json;
}

}  // namespace

// ---------------------------------------------------------------------------
// Queue and Entry

struct FeedWatcher::Queue {
  explicit Queue(size_t capacity) : capacity(capacity) {}

  // A step event: dropped and counted when the queue is full.
  void PushStep(FeedEvent event) {
    {
      std::lock_guard<std::mutex> lock(mu);
      if (ended) return;
      if (missed > 0 || steps_queued >= capacity) {
        ++missed;
        return;
      }
      ++steps_queued;
      events.push_back(std::move(event));
    }
    ready.notify_one();
  }
  // Any other event: always queued (a session makes few of them).
  void Push(FeedEvent event, bool last = false) {
    {
      std::lock_guard<std::mutex> lock(mu);
      if (ended) return;
      if (missed > 0) FlushMissed();
      events.push_back(std::move(event));
      ended = last;
    }
    ready.notify_one();
  }
  void FlushMissed() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu) {
    events.push_back(Event("missed", Json{{"missed", missed}}));
    missed = 0;
  }

  const size_t capacity;
  // The steps the watcher's snapshot counted: step events of earlier steps
  // are not queued (set before the queue is registered, under Entry::mu).
  uint64_t first_step = 0;
  std::mutex mu;
  std::condition_variable ready;
  std::deque<FeedEvent> events ABSL_GUARDED_BY(mu);
  size_t steps_queued ABSL_GUARDED_BY(mu) = 0;  // step events in `events`
  uint64_t missed ABSL_GUARDED_BY(mu) = 0;      // dropped since the last read
  bool ended ABSL_GUARDED_BY(mu) = false;       // the end event is queued
};

struct FeedWatcher::Entry {
  Entry(uint64_t s, const v1::SessionInfo& i)
      : session(s), info(i), started_unix_ms(NowUnixMs()) {}

  const uint64_t session;
  const v1::SessionInfo info;
  const int64_t started_unix_ms;
  std::atomic<bool> watched{false};  // the session's watch flag
  std::atomic<uint32_t> steps{0};    // written by the session's thread only

  std::mutex mu;
  bool detected ABSL_GUARDED_BY(mu) = false;
  std::string cause ABSL_GUARDED_BY(mu);
  Json last_identification ABSL_GUARDED_BY(mu);  // null before one
  std::vector<std::shared_ptr<Queue>> queues ABSL_GUARDED_BY(mu);
};

FeedWatcher::FeedWatcher(EpisodeFeed* feed, std::shared_ptr<Entry> entry,
                         std::shared_ptr<Queue> queue, uint64_t session)
    : feed_(feed),
      entry_(std::move(entry)),
      queue_(std::move(queue)),
      session_(session) {}

FeedWatcher::~FeedWatcher() { feed_->Unwatch(entry_, queue_); }

bool FeedWatcher::Next(std::chrono::milliseconds timeout,
                       std::vector<FeedEvent>* out) {
  std::unique_lock<std::mutex> lock(queue_->mu);
  if (queue_->events.empty() && queue_->missed == 0) {
    if (queue_->ended) return false;  // the end was delivered before
    queue_->ready.wait_for(lock, timeout, [this] {
      return !queue_->events.empty() || queue_->missed > 0;
    });
  }
  if (queue_->missed > 0) queue_->FlushMissed();
  for (FeedEvent& event : queue_->events) out->push_back(std::move(event));
  queue_->events.clear();
  queue_->steps_queued = 0;
  return true;
}

// ---------------------------------------------------------------------------
// Observer

class EpisodeFeed::Observer final : public SessionObserver {
 public:
  Observer(EpisodeFeed* feed, std::unique_ptr<SessionObserver> inner)
      : feed_(feed), inner_(std::move(inner)) {}

  void OnStep(const std::vector<std::string>& engines,
              const std::vector<double>& seconds) override {
    if (inner_ != nullptr) inner_->OnStep(engines, seconds);
    // One writer (the session's thread). Sequentially consistent, as are
    // the session's load of `watched` after it and, in Watch, the store of
    // `watched` and then the load of this count: with weaker orders each
    // side could miss the other's write (a store buffered past a load), and
    // a step taken while a watcher joins would be in neither the snapshot
    // nor the stream.
    if (entry_ != nullptr) {
      entry_->steps.store(entry_->steps.load(std::memory_order_relaxed) + 1,
                          std::memory_order_seq_cst);
    }
  }
  void OnRefused(int code) override {
    if (inner_ != nullptr) inner_->OnRefused(code);
  }
  void OnDetection(const v1::Detection& detection) override {
    if (inner_ != nullptr) inner_->OnDetection(detection);
    if (entry_ != nullptr) {
      std::lock_guard<std::mutex> lock(entry_->mu);
      entry_->detected = true;
    }
  }
  void OnIdentification(const v1::Identification& identification,
                        const std::vector<double>& seconds) override {
    if (inner_ != nullptr) inner_->OnIdentification(identification, seconds);
  }
  void OnRawCounts(const RawCounts& delta) override {
    if (inner_ != nullptr) inner_->OnRawCounts(delta);
  }
  const std::atomic<bool>* WatchFlag(const v1::SessionInfo& info) override {
    entry_ = feed_->Open(info);
    return &entry_->watched;
  }
  void OnWatchedStep(const v1::SessionInfo& info,
                     const v1::Observation& observation,
                     const v1::StepResult& step) override {
    if (entry_ == nullptr) return;
    const FeedEvent event = Event("step", StepJson(observation, step));
    std::lock_guard<std::mutex> lock(entry_->mu);
    for (const std::shared_ptr<Queue>& queue : entry_->queues) {
      if (step.step() >= queue->first_step) queue->PushStep(event);
    }
  }
  void OnSessionIdentification(const v1::SessionInfo& info,
                               const v1::Identification& id) override {
    if (entry_ != nullptr) feed_->Identified(entry_, id);
  }
  void OnSessionClosed(const v1::SessionInfo& info) override {
    if (entry_ != nullptr) feed_->Close(entry_);
    entry_ = nullptr;
  }

 private:
  EpisodeFeed* const feed_;
  const std::unique_ptr<SessionObserver> inner_;
  std::shared_ptr<Entry> entry_;  // of the session served now
};

// ---------------------------------------------------------------------------
// EpisodeFeed

EpisodeFeed::EpisodeFeed(EpisodeFeedOptions options)
    : options_(std::move(options)) {}

EpisodeFeed::~EpisodeFeed() { Shutdown(); }

std::unique_ptr<SessionObserver> EpisodeFeed::NewObserver(
    std::unique_ptr<SessionObserver> inner) {
  return std::make_unique<Observer>(this, std::move(inner));
}

std::shared_ptr<FeedWatcher::Entry> EpisodeFeed::Open(
    const v1::SessionInfo& info) {
  std::lock_guard<std::mutex> lock(mu_);
  const uint64_t session = next_session_++;
  auto entry = std::make_shared<Entry>(session, info);
  active_.emplace(session, entry);
  return entry;
}

void EpisodeFeed::Close(const std::shared_ptr<Entry>& entry) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    active_.erase(entry->session);
  }
  std::lock_guard<std::mutex> lock(entry->mu);
  const Json end = {{"reason", "closed"},
                    {"steps", entry->steps.load(std::memory_order_relaxed)}};
  for (const std::shared_ptr<Queue>& queue : entry->queues) {
    queue->Push(Event("end", end), /*last=*/true);
  }
  entry->watched.store(false, std::memory_order_relaxed);
}

void EpisodeFeed::Identified(const std::shared_ptr<Entry>& entry,
                             const v1::Identification& id) {
  Json recent = {
      {"session", entry->session},
      {"episodeId", entry->info.episode_id()},
      {"modelSet", entry->info.model_set()},
      {"modelVersion", entry->info.model_version()},
      {"unixMs", NowUnixMs()},
      {"trigger",
       Short(v1::Identification::Trigger_Name(id.trigger()), "TRIGGER_")},
      {"cause", id.cause()},
      {"unknown", id.unknown()},
      {"steps", id.steps()},
      {"t", id.t()}};
  const v1::EngineVerdict* onset = OnsetVerdict(id);
  recent["onsetT"] = onset != nullptr ? Json(onset->onset_t()) : Json(nullptr);
  Json verdicts = Json::array();
  for (const v1::EngineVerdict& verdict : id.verdicts()) {
    verdicts.push_back(
        {{"engine", verdict.engine()}, {"cause", verdict.cause()}});
  }
  recent["verdicts"] = std::move(verdicts);
  {
    std::lock_guard<std::mutex> lock(mu_);
    recent_.push_front(recent.dump());
    while (recent_.size() > options_.recent_identifications) recent_.pop_back();
  }
  Json json = IdentificationJson(id);
  std::lock_guard<std::mutex> lock(entry->mu);
  entry->cause = id.cause();
  if (id.has_detection()) entry->detected = true;
  entry->last_identification = json;
  if (entry->queues.empty()) return;
  const FeedEvent event = Event("identification", json);
  for (const std::shared_ptr<Queue>& queue : entry->queues) queue->Push(event);
}

absl::StatusOr<std::unique_ptr<FeedWatcher>> EpisodeFeed::Watch(
    const std::string& episode_id) {
  // mu_ is held throughout, so that Shutdown sees the new queue.
  std::lock_guard<std::mutex> feed_lock(mu_);
  if (shut_down_) return absl::UnavailableError("the server is shutting down");
  std::shared_ptr<Entry> entry;
  for (auto it = active_.rbegin(); it != active_.rend(); ++it) {
    if (it->second->info.episode_id() == episode_id) {
      entry = it->second;
      break;
    }
  }
  if (entry == nullptr) {
    return absl::NotFoundError(
        absl::StrFormat("no running episode %s (GET /v1/episodes lists them)",
                        QuoteClient(episode_id)));
  }
  if (watchers_.load() >= options_.max_watchers) {
    return absl::ResourceExhaustedError(
        absl::StrFormat("%d watchers are open, the most this server takes "
                        "(--dashboard-max-watchers %d)",
                        watchers_.load(), options_.max_watchers));
  }
  watchers_.fetch_add(1);
  auto queue =
      std::make_shared<Queue>(std::max<uint32_t>(1, options_.queue_length));
  {
    // `watched` first, then the count for the snapshot (both sequentially
    // consistent, as the session's count and its load of `watched`): a
    // step the session took is in the snapshot, or it saw `watched` and
    // sends its event, which waits for entry->mu and so comes after the
    // snapshot; one that did both is dropped by first_step.
    std::lock_guard<std::mutex> lock(entry->mu);
    entry->watched.store(true, std::memory_order_seq_cst);
    const v1::SessionInfo& info = entry->info;
    queue->first_step = entry->steps.load(std::memory_order_seq_cst);
    Json snapshot = {
        {"session", entry->session},
        {"episodeId", info.episode_id()},
        {"modelSet", info.model_set()},
        {"modelVersion", info.model_version()},
        {"classes", std::vector<std::string>(info.classes().begin(),
                                             info.classes().end())},
        {"engines", std::vector<std::string>(info.engines().begin(),
                                             info.engines().end())},
        {"nominalDetector", info.nominal_detector()},
        {"startedUnixMs", entry->started_unix_ms},
        {"steps", queue->first_step},
        {"detected", entry->detected},
        {"cause", entry->cause},
        {"identification", entry->last_identification}};
    queue->Push(Event("snapshot", snapshot));
    entry->queues.push_back(queue);
  }
  const uint64_t session = entry->session;
  return std::unique_ptr<FeedWatcher>(
      new FeedWatcher(this, std::move(entry), std::move(queue), session));
}

void EpisodeFeed::Unwatch(const std::shared_ptr<Entry>& entry,
                          const std::shared_ptr<Queue>& queue) {
  {
    std::lock_guard<std::mutex> lock(entry->mu);
    auto& queues = entry->queues;
    queues.erase(std::remove(queues.begin(), queues.end(), queue),
                 queues.end());
    if (queues.empty()) entry->watched.store(false, std::memory_order_relaxed);
  }
  watchers_.fetch_sub(1);
}

std::vector<ActiveEpisode> EpisodeFeed::Active() const {
  std::vector<std::shared_ptr<Entry>> entries;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& [session, entry] : active_) entries.push_back(entry);
  }
  std::vector<ActiveEpisode> out;
  for (const std::shared_ptr<Entry>& entry : entries) {
    ActiveEpisode& episode = out.emplace_back();
    episode.session = entry->session;
    episode.episode_id = entry->info.episode_id();
    episode.model_set = entry->info.model_set();
    episode.model_version = entry->info.model_version();
    episode.started_unix_ms = entry->started_unix_ms;
    episode.steps = entry->steps.load(std::memory_order_relaxed);
    std::lock_guard<std::mutex> lock(entry->mu);
    episode.detected = entry->detected;
    episode.cause = entry->cause;
    episode.watchers = static_cast<uint32_t>(entry->queues.size());
  }
  return out;
}

std::string EpisodeFeed::ActiveJson() const {
  Json episodes = Json::array();
  for (const ActiveEpisode& e : Active()) {
    episodes.push_back({{"session", e.session},
                        {"episodeId", e.episode_id},
                        {"modelSet", e.model_set},
                        {"modelVersion", e.model_version},
                        {"startedUnixMs", e.started_unix_ms},
                        {"steps", e.steps},
                        {"detected", e.detected},
                        {"cause", e.cause},
                        {"watchers", e.watchers}});
  }
  return Json{{"episodes", std::move(episodes)}}.dump();
}

std::string EpisodeFeed::RecentJson() const {
  std::string out = "{\"identifications\":[";
  std::lock_guard<std::mutex> lock(mu_);
  for (size_t i = 0; i < recent_.size(); ++i) {
    if (i > 0) out += ',';
    out += recent_[i];
  }
  return out + "]}";
}

void EpisodeFeed::Shutdown() {
  std::vector<std::shared_ptr<Entry>> entries;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (shut_down_) return;
    shut_down_ = true;
    for (const auto& [session, entry] : active_) entries.push_back(entry);
  }
  for (const std::shared_ptr<Entry>& entry : entries) {
    std::lock_guard<std::mutex> lock(entry->mu);
    for (const std::shared_ptr<Queue>& queue : entry->queues) {
      queue->Push(Event("end", Json{{"reason", "shutdown"}}), /*last=*/true);
    }
    entry->watched.store(false, std::memory_order_relaxed);
  }
}

}  // namespace wentwrong::service
