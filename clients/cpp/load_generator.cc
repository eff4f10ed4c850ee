#include "clients/cpp/load_generator.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "clients/cpp/episode_client.h"
#include "clients/cpp/episode_requests.h"
#include "clients/cpp/tick_lateness.h"
#include "grpcpp/grpcpp.h"
#include "wentwrong/v1/service.grpc.pb.h"

namespace wentwrong::client {
namespace {

using Clock = std::chrono::steady_clock;
using Request = v1::EpisodeRequest;
using Response = v1::EpisodeResponse;
constexpr size_t kMaxErrorExamples = 5;

// One episode's requests, and for the raw load when each is due: seconds
// after its stream started (a request without a time is due with the one
// before it). `due` is empty for the fused load.
struct EpisodeStream {
  std::vector<Request> requests;
  std::vector<double> due;
};

EpisodeStream Timed(std::vector<Request> requests) {
  EpisodeStream stream;
  stream.due.reserve(requests.size());
  double last = 0;
  for (const Request& r : requests) {
    last = std::max(last, RequestTime(r).value_or(last));
    stream.due.push_back(last);
  }
  stream.requests = std::move(requests);
  return stream;
}

// What one stream counted; read by the pacing thread once it is done.
struct CallStats {
  uint64_t observations_sent = 0;
  uint64_t requests_sent = 0;
  uint64_t raw_samples_sent = 0;
  uint64_t observations_answered = 0;
  uint64_t request_errors = 0;
  uint64_t skipped_ticks = 0;
  bool completed = false;
  std::vector<float> latencies;  // seconds
  std::vector<float> interval;   // those not yet taken by an interval report
  std::vector<std::string> error_examples;
  // Answers but SessionInfo (what Resume.answers_received counts), the
  // session's model version, the End identification's cause, and (when the
  // call tracks them) the seqs of the step and error answers.
  uint64_t answers = 0;
  std::string model_version;
  std::string end_cause;
  std::vector<uint64_t> answered_seqs;
};

// How a call runs beyond the plain stream: cancelled once `cancel_at`
// requests (Start included) have been queued (0: never); resuming, with
// the first `replay` requests (Start included) written at once on the
// first tick; tracking the seqs answered.
struct CallPlan {
  size_t cancel_at = 0;
  size_t replay = 0;
  bool track = false;
  // Closed loop: observations kept unanswered (0: one request per tick).
  size_t in_flight = 0;
};

// One episode on one stream. The pacing thread calls Advance() once per
// tick; gRPC's threads run the reactions. A hold keeps OnDone away until
// the write side is finished, so Advance never writes on a finished call;
// the owner deletes the call after done() turns true (OnDone's last act).
class EpisodeCall final : public grpc::ClientBidiReactor<Request, Response> {
 public:
  EpisodeCall(v1::AnomalyService::Stub* stub, const EpisodeStream* stream,
              Request start, const std::atomic<bool>* measuring, int max_queued,
              CallPlan plan = {})
      : requests_(&stream->requests),
        due_(&stream->due),
        start_(std::move(start)),
        measuring_(measuring),
        max_queued_(static_cast<size_t>(max_queued)),
        plan_(plan) {
    stub->async()->StreamEpisode(&context_, this);  // binds the stream
    AddHold();                                      // (needs the bound stream)
    StartRead(&response_);
    StartCall();
  }

  // Queues this tick's request (Start and the first observation on the
  // first tick; End, as the last write, after the last observation); with
  // due times (the raw load), every request due by `now` instead, the
  // stream's time starting at its first tick.
  //
  // A planned cancel happens on the tick that would queue request
  // plan.cancel_at; a resumed call queues its replay on its first tick.
  void Advance(Clock::time_point now) {
    const Request* write = nullptr;
    bool last = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (writes_closed_ || cut_ || next_ > requests_->size()) return;
      if (plan_.cancel_at > 0 && next_ >= plan_.cancel_at) {
        cut_ = true;
        context_.TryCancel();
        return;
      }
      if (plan_.in_flight == 0 && queue_.size() >= max_queued_) {
        ++stats_.skipped_ticks;
        return;
      }
      if (next_ == 0) {
        queue_.push_back(&start_), ++next_, started_ = now;
        // A resumed stream resends what the broken one had sent, at once.
        while (next_ < plan_.replay && next_ < requests_->size()) {
          queue_.push_back(&(*requests_)[next_++]);
        }
      }
      if (plan_.in_flight > 0) {
        FillLocked();
      } else if (due_->empty()) {
        if (next_ < requests_->size()) queue_.push_back(&(*requests_)[next_]);
        ++next_;
      } else {
        const double elapsed =
            std::chrono::duration<double>(now - started_).count();
        while (next_ < requests_->size() && (*due_)[next_] <= elapsed) {
          if (queue_.size() >= max_queued_) {
            ++stats_.skipped_ticks;
            break;
          }
          queue_.push_back(&(*requests_)[next_++]);
        }
      }
      if (!writing_ && !queue_.empty()) write = PopLocked(&last);
    }
    if (write != nullptr) Write(write, last);
  }

  void Cancel() { context_.TryCancel(); }
  bool done() const { return done_.load(std::memory_order_acquire); }
  // Valid once done(): the status, and whether the call was cut by its
  // plan (CallPlan.cancel_at) and how many requests it had queued then.
  const grpc::Status& status() const { return status_; }
  bool cut() const { return cut_; }
  size_t queued() const { return next_; }
  CallStats& stats() { return stats_; }

  // Moves the latencies timed since the last call into *out, and adds the
  // refused requests and skipped ticks so far to the counters.
  void TakeInterval(std::vector<float>* out, uint64_t* request_errors,
                    uint64_t* skipped_ticks) {
    std::lock_guard<std::mutex> lock(mu_);
    out->insert(out->end(), stats_.interval.begin(), stats_.interval.end());
    stats_.interval.clear();
    *request_errors += stats_.request_errors;
    *skipped_ticks += stats_.skipped_ticks;
  }

  void OnWriteDone(bool ok) override {
    const Request* write = nullptr;
    bool last = false, release = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      writing_ = false;
      if (!ok || writes_closed_ || last_written_) {
        release = CloseWritesLocked();
      } else if (!queue_.empty()) {
        write = PopLocked(&last);
      }
    }
    if (write != nullptr) Write(write, last);
    if (release) RemoveHold();
  }

  void OnReadDone(bool ok) override {
    if (!ok) {
      bool release;
      {
        std::lock_guard<std::mutex> lock(mu_);
        release = CloseWritesLocked();
      }
      if (release) RemoveHold();
      return;
    }
    bool last = false;
    const Request* write = Record(response_, &last);
    response_.Clear();
    if (write != nullptr) Write(write, last);
    StartRead(&response_);
  }

  void OnDone(const grpc::Status& status) override {
    status_ = status;
    done_.store(true, std::memory_order_release);
  }

 private:
  struct Pending {
    uint64_t seq;
    Clock::time_point written;
  };

  // Closed loop: queues the requests that follow until in_flight
  // observations are unanswered (the others do not count: no answer is due
  // for a plan event, and End goes out when its turn comes), never past a
  // planned cut (Advance makes it) nor beyond the write queue's bound.
  void FillLocked() {
    while (next_ < requests_->size() && unanswered_ < plan_.in_flight &&
           queue_.size() < max_queued_ &&
           (plan_.cancel_at == 0 || next_ < plan_.cancel_at)) {
      const Request* r = &(*requests_)[next_++];
      if (r->has_observation()) ++unanswered_;
      queue_.push_back(r);
    }
    if (next_ == requests_->size()) ++next_;  // as the paced calls count
  }

  // The next queued write; notes when an observation or raw request goes
  // out.
  const Request* PopLocked(bool* last) {
    const Request* write = queue_.front();
    queue_.pop_front();
    writing_ = true;
    *last = write->has_end();
    last_written_ = *last;
    if (write->has_start() || write->has_end()) return write;
    ++stats_.requests_sent;
    if (write->has_observation()) ++stats_.observations_sent;
    if (write->has_raw()) ++stats_.raw_samples_sent;
    if (write->has_raw_batch()) {
      stats_.raw_samples_sent += write->raw_batch().samples_size();
    }
    if (write->has_observation() || write->has_raw() ||
        write->has_raw_batch()) {
      pending_.push_back({write->seq(), Clock::now()});
    }
    return write;
  }

  void Write(const Request* write, bool last) {
    if (last) {
      StartWriteLast(write, grpc::WriteOptions());
    } else {
      StartWrite(write);
    }
  }

  // Ends the write side; true when the caller must release the hold:
  // exactly once, and never while a write is committed (popped, its
  // StartWrite perhaps not yet called), whose OnWriteDone releases it.
  bool CloseWritesLocked() {
    writes_closed_ = true;
    queue_.clear();
    if (writing_ || hold_released_) return false;
    hold_released_ = true;
    return true;
  }

  // Counts an answer; in closed loop returns the next write to start, if
  // one is due and none is in flight (*last: it is End).
  const Request* Record(const Response& response, bool* last) {
    const Clock::time_point now = Clock::now();
    const bool measuring = measuring_->load(std::memory_order_relaxed);
    std::lock_guard<std::mutex> lock(mu_);
    if (response.has_session()) {
      stats_.model_version = response.session().model_version();
      return nullptr;
    }
    ++stats_.answers;
    if (response.has_identification() && response.identification().trigger() ==
                                             v1::Identification::TRIGGER_END) {
      stats_.completed = true;
      stats_.end_cause = response.identification().cause();
    }
    if (!response.has_step() && !response.has_error()) return nullptr;
    if (plan_.track) stats_.answered_seqs.push_back(response.seq());
    if (response.has_error()) {
      ++stats_.request_errors;
      if (stats_.error_examples.size() < kMaxErrorExamples) {
        stats_.error_examples.push_back(absl::StrCat(
            "seq ", response.seq(), ": ", response.error().message()));
      }
    }
    while (!pending_.empty() && pending_.front().seq < response.seq()) {
      pending_.pop_front();
    }
    // Kept until a later request is answered: a raw request may close
    // several ticks.
    if (pending_.empty() || pending_.front().seq != response.seq()) {
      return nullptr;
    }
    if (measuring && response.has_step()) {
      ++stats_.observations_answered;
      const float latency =
          std::chrono::duration<float>(now - pending_.front().written).count();
      stats_.latencies.push_back(latency);
      stats_.interval.push_back(latency);
    }
    if (plan_.in_flight == 0 || response.seq() <= last_counted_seq_) {
      return nullptr;
    }
    // Closed loop: an observation's one answer (a step or its refusal).
    last_counted_seq_ = response.seq();
    if (unanswered_ > 0) --unanswered_;
    if (writes_closed_ || cut_) return nullptr;
    FillLocked();
    if (writing_ || queue_.empty()) return nullptr;
    return PopLocked(last);
  }

  grpc::ClientContext context_;
  const std::vector<Request>* const requests_;
  const std::vector<double>* const due_;  // empty: one request per tick
  const Request start_;
  const std::atomic<bool>* const measuring_;
  const size_t max_queued_;
  const CallPlan plan_;
  bool cut_ = false;   // set by the pacing thread, under mu_
  Response response_;  // the read in flight
  std::atomic<bool> done_{false};
  grpc::Status status_;

  std::mutex mu_;
  std::deque<const Request*> queue_;  // guarded by mu_
  std::deque<Pending> pending_;       // guarded by mu_
  size_t next_ = 0;                   // next index of *requests_ to queue
  size_t unanswered_ = 0;             // closed loop: observations out
  uint64_t last_counted_seq_ = 0;     // closed loop: the last one answered
  Clock::time_point started_;         // the stream's first tick
  bool writing_ = false;
  bool last_written_ = false;
  bool writes_closed_ = false;
  bool hold_released_ = false;
  CallStats stats_;  // guarded by mu_ while the call runs
};

// The totals of a run, merged from every finished stream.
struct Totals {
  LoadReport report;
  std::vector<float> latencies;
  std::vector<float> interval;  // of streams done since the last report
  // Per episode, the End cause of its first uninterrupted stream; empty
  // until one ended.
  std::vector<std::string> causes;

  // `cancelled`: the generator cut the stream (CANCELLED is not an error);
  // `expected`: the status is one the caller handles.
  void Add(CallStats& stats, const grpc::Status& status, bool cancelled,
           bool expected = false) {
    report.observations_sent += stats.observations_sent;
    report.requests_sent += stats.requests_sent;
    report.raw_samples_sent += stats.raw_samples_sent;
    report.observations_answered += stats.observations_answered;
    report.request_errors += stats.request_errors;
    report.skipped_ticks += stats.skipped_ticks;
    if (stats.completed) ++report.episodes_completed;
    latencies.insert(latencies.end(), stats.latencies.begin(),
                     stats.latencies.end());
    interval.insert(interval.end(), stats.interval.begin(),
                    stats.interval.end());
    stats.interval.clear();
    for (std::string& e : stats.error_examples) AddExample(std::move(e));
    const bool ours =
        cancelled && status.error_code() == grpc::StatusCode::CANCELLED;
    if (!status.ok() && !ours && !expected) {
      ++report.stream_errors;
      AddExample(absl::StrCat("stream: ", status.error_code(), " ",
                              status.error_message()));
    }
  }
  void AddExample(std::string example) {
    if (report.error_examples.size() < kMaxErrorExamples) {
      report.error_examples.push_back(std::move(example));
    }
  }
};

// The request index (Start is 0) at which a reconnecting robot cuts its
// stream: between a quarter and three quarters of the episode, spread by
// robot and stream.
size_t CutPoint(size_t requests, int robot, uint64_t stream) {
  const uint64_t h =
      (static_cast<uint64_t>(robot) * 2654435761u + stream * 40503u) % 1000;
  const size_t lo = std::max<size_t>(2, requests / 4);
  const size_t span = std::max<size_t>(1, requests / 2);
  return std::min(requests - 1, lo + static_cast<size_t>(h * span / 1000));
}

// Why a reopened episode's answers are not complete; empty when they are:
// the stream ended OK with the End identification, every observation of
// `stream` answered exactly once in `seqs`, the cause `reference` (when
// known).
std::string CheckComplete(const EpisodeStream& stream,
                          std::vector<uint64_t> seqs, const CallStats& stats,
                          const grpc::Status& status,
                          const std::string& reference) {
  if (!status.ok() || !stats.completed) {
    return absl::StrCat("the reopened stream ended with status ",
                        status.error_code(), " \"", status.error_message(),
                        "\"", stats.completed ? "" : " before End");
  }
  std::vector<uint64_t> want;
  for (const Request& r : stream.requests) {
    if (r.has_observation()) want.push_back(r.seq());
  }
  std::sort(seqs.begin(), seqs.end());
  if (seqs != want) {
    size_t duplicates = 0;
    for (size_t i = 1; i < seqs.size(); ++i)
      duplicates += seqs[i] == seqs[i - 1];
    return absl::StrCat(seqs.size(), " step answers for ", want.size(),
                        " observations (", duplicates, " duplicated)");
  }
  if (!reference.empty() && stats.end_cause != reference) {
    return absl::StrCat("cause ", stats.end_cause,
                        ", uninterrupted: ", reference);
  }
  return "";
}

// One robot: its streams one after another, driven by the pacing thread
// only (which alone creates, advances and deletes its calls). A
// reconnecting robot cuts each episode's stream once and reopens it
// (LoadOptions.reconnect_fraction).
class Robot {
 public:
  Robot(int index, v1::AnomalyService::Stub* stub,
        const std::vector<EpisodeStream>* episodes,
        const std::atomic<bool>* measuring, int max_queued, int in_flight,
        bool reconnecting = false, bool resume = false)
      : index_(index),
        stub_(stub),
        episodes_(episodes),
        measuring_(measuring),
        max_queued_(max_queued),
        in_flight_(static_cast<size_t>(in_flight)),
        reconnecting_(reconnecting),
        resume_(resume) {}

  void Tick(Totals& totals, Clock::time_point now) {
    if (call_ != nullptr && call_->done()) Harvest(totals);
    if (call_ == nullptr) StartNext(totals);
    call_->Advance(now);
  }
  bool open() const { return call_ != nullptr && !call_->done(); }
  void Cancel() {
    if (!open()) return;
    cancelled_ = true;
    call_->Cancel();
  }
  // Once every call is done.
  void Finish(Totals& totals) {
    if (call_ != nullptr) Harvest(totals);
  }
  // EpisodeCall::TakeInterval of the open call.
  void TakeInterval(std::vector<float>* out, uint64_t* request_errors,
                    uint64_t* skipped_ticks) {
    if (call_ != nullptr)
      call_->TakeInterval(out, request_errors, skipped_ticks);
  }

 private:
  // A cut episode to reopen: the broken stream's answers.
  struct Reopen {
    size_t which = 0;
    std::string episode_id;
    bool resume = false;
    uint64_t answers = 0;
    std::string model_version;
    std::vector<uint64_t> seqs;
    size_t queued = 0;
    bool open = false;  // its reopened stream is running
  };

  void Harvest(Totals& totals) {
    CallStats& stats = call_->stats();
    const grpc::Status& status = call_->status();
    if (!reconnecting_ || cancelled_) {
      if (!reconnecting_ && stats.completed && totals.causes[which_].empty()) {
        totals.causes[which_] = stats.end_cause;
      }
      totals.Add(stats, status, cancelled_);
      call_.reset();
      return;
    }
    if (call_->cut() && !reopen_.has_value()) {  // the planned cut: reopen
      ++totals.report.reconnects;
      Reopen r;
      r.which = which_;
      r.episode_id = episode_id_;
      r.model_version = stats.model_version;
      r.resume = resume_ && !r.model_version.empty();
      r.answers = stats.answers;
      r.seqs = std::move(stats.answered_seqs);
      r.queued = call_->queued();
      reopen_ = std::move(r);
      totals.Add(stats, status, /*cancelled=*/true);
      call_.reset();
      return;
    }
    if (!reopen_.has_value()) {  // failed before its cut
      totals.Add(stats, status, false);
      call_.reset();
      return;
    }
    if (reopen_->resume &&
        status.error_code() == grpc::StatusCode::FAILED_PRECONDITION &&
        absl::StrContains(status.error_message(), "version")) {
      // A reload swapped the model version: start the episode over.
      ++totals.report.resume_refused;
      totals.Add(stats, status, false, /*expected=*/true);
      reopen_->resume = false;
      reopen_->open = false;
      call_.reset();
      return;
    }
    std::vector<uint64_t> seqs = std::move(stats.answered_seqs);
    if (reopen_->resume) {
      seqs.insert(seqs.end(), reopen_->seqs.begin(), reopen_->seqs.end());
    }
    const std::string wrong =
        CheckComplete((*episodes_)[which_], std::move(seqs), stats, status,
                      totals.causes[which_]);
    if (wrong.empty()) {
      ++totals.report.reconnects_checked;
    } else {
      ++totals.report.reconnect_failures;
      totals.AddExample(
          absl::StrCat("reconnect: ", reopen_->episode_id, ": ", wrong));
    }
    totals.Add(stats, status, false, /*expected=*/!wrong.empty());
    reopen_.reset();
    call_.reset();
  }

  void StartNext(Totals& totals) {
    if (reopen_.has_value()) {
      which_ = reopen_->which;
      const EpisodeStream& stream = (*episodes_)[which_];
      Request start = stream.requests.front();
      CallPlan plan;
      plan.track = true;
      plan.in_flight = in_flight_;
      if (reopen_->resume) {
        start.mutable_start()->set_episode_id(reopen_->episode_id);
        v1::Resume* resume =
            start.mutable_start()->mutable_options()->mutable_resume();
        resume->set_answers_received(reopen_->answers);
        resume->set_model_version(reopen_->model_version);
        plan.replay = reopen_->queued;
        ++totals.report.resumed;
      } else {
        start.mutable_start()->set_episode_id(reopen_->episode_id + "-again");
      }
      reopen_->open = true;
      call_ = std::make_unique<EpisodeCall>(stub_, &stream, std::move(start),
                                            measuring_, max_queued_, plan);
      return;
    }
    which_ = (index_ + streams_) % episodes_->size();
    const EpisodeStream& stream = (*episodes_)[which_];
    Request start = stream.requests.front();
    episode_id_ = absl::StrCat("robot", index_, "-", streams_, "-",
                               start.start().episode_id());
    start.mutable_start()->set_episode_id(episode_id_);
    CallPlan plan;
    plan.in_flight = in_flight_;
    if (reconnecting_) {
      plan.cancel_at = CutPoint(stream.requests.size(), index_, streams_);
      plan.track = true;
    }
    ++streams_;
    ++totals.report.episodes_started;
    call_ = std::make_unique<EpisodeCall>(stub_, &stream, std::move(start),
                                          measuring_, max_queued_, plan);
  }

  const int index_;
  v1::AnomalyService::Stub* const stub_;
  const std::vector<EpisodeStream>* const episodes_;
  const std::atomic<bool>* const measuring_;
  const int max_queued_;
  const size_t in_flight_;
  const bool reconnecting_;
  const bool resume_;
  std::unique_ptr<EpisodeCall> call_;
  size_t which_ = 0;        // the episode of call_
  std::string episode_id_;  // its Start.episode_id
  std::optional<Reopen> reopen_;
  uint64_t streams_ = 0;
  bool cancelled_ = false;
};

// Whole clients for a fraction of the robots.
int MixCount(int robots, double fraction) {
  return static_cast<int>(std::lround(robots * fraction));
}

absl::Status ValidateOptions(const std::vector<Episode>& episodes,
                             const LoadOptions& o) {
  auto bad = [](const char* field, double value, const char* want) {
    return absl::InvalidArgumentError(
        absl::StrCat("LoadOptions.", field, ": ", value, " is not ", want));
  };
  if (episodes.empty()) {
    return absl::InvalidArgumentError("RunLoad: no episodes to stream");
  }
  if (o.robots < 1) return bad("robots", o.robots, ">= 1");
  if (o.channels < 1) return bad("channels", o.channels, ">= 1");
  if (o.max_queued_writes < 1) {
    return bad("max_queued_writes", o.max_queued_writes, ">= 1");
  }
  if (o.in_flight < 0 || o.in_flight > o.max_queued_writes + 1) {
    return bad("in_flight", o.in_flight, "in 0..max_queued_writes + 1");
  }
  if (o.pacing_threads < 1) {
    return bad("pacing_threads", o.pacing_threads, ">= 1");
  }
  if (!(o.rate_hz > 0) || !std::isfinite(o.rate_hz)) {
    return bad("rate_hz", o.rate_hz, "> 0");
  }
  if (!(o.duration_seconds > 0) || !std::isfinite(o.duration_seconds)) {
    return bad("duration_seconds", o.duration_seconds, "> 0");
  }
  if (!(o.raw_check_hz > 0) || !std::isfinite(o.raw_check_hz)) {
    return bad("raw_check_hz", o.raw_check_hz, "> 0");
  }
  if (!std::isfinite(o.raw_batch_seconds)) {
    return bad("raw_batch_seconds", o.raw_batch_seconds, "finite");
  }
  if (!(o.connect_timeout_seconds > 0)) {
    return bad("connect_timeout_seconds", o.connect_timeout_seconds, "> 0");
  }
  for (const auto& [field, value] :
       {std::pair{"idle_fraction", o.idle_fraction},
        std::pair{"misbehave_fraction", o.misbehave_fraction},
        std::pair{"reconnect_fraction", o.reconnect_fraction}}) {
    if (!(value >= 0 && value <= 1)) return bad(field, value, "in 0..1");
  }
  if (MixCount(o.robots, o.idle_fraction) +
          MixCount(o.robots, o.misbehave_fraction) >=
      o.robots) {
    return absl::InvalidArgumentError(
        absl::StrCat("LoadOptions.idle_fraction ", o.idle_fraction,
                     " and misbehave_fraction ", o.misbehave_fraction,
                     " leave none of ", o.robots, " robots streaming"));
  }
  if (!(o.report_every_seconds >= 0) ||
      !std::isfinite(o.report_every_seconds)) {
    return bad("report_every_seconds", o.report_every_seconds, ">= 0");
  }
  if (!(o.mix.misbehave_pause_seconds >= 0)) {
    return bad("mix.misbehave_pause_seconds", o.mix.misbehave_pause_seconds,
               ">= 0");
  }
  if (!(o.mix.not_reading_seconds >= 0)) {
    return bad("mix.not_reading_seconds", o.mix.not_reading_seconds, ">= 0");
  }
  if (!(o.mix.give_up_seconds > 0)) {
    return bad("mix.give_up_seconds", o.mix.give_up_seconds, "> 0");
  }
  return absl::OkStatus();
}

// Channels that do not share a connection (a local subchannel pool each).
absl::StatusOr<std::vector<std::unique_ptr<v1::AnomalyService::Stub>>>
ConnectStubs(const std::string& target, const LoadOptions& o) {
  std::vector<std::unique_ptr<v1::AnomalyService::Stub>> stubs;
  const auto deadline =
      std::chrono::system_clock::now() +
      std::chrono::duration_cast<std::chrono::system_clock::duration>(
          std::chrono::duration<double>(o.connect_timeout_seconds));
  for (int i = 0; i < o.channels; ++i) {
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
    // The token goes on every call of the channel, so every context the
    // robots make carries it.
    absl::StatusOr<std::shared_ptr<grpc::Channel>> made =
        MakeChannel(target, o.security, o.max_message_bytes, args);
    if (!made.ok()) return made.status();
    std::shared_ptr<grpc::Channel> channel = *std::move(made);
    if (!channel->WaitForConnected(deadline)) {
      return absl::UnavailableError(
          absl::StrCat("could not connect to ", target, " within ",
                       o.connect_timeout_seconds, " s"));
    }
    stubs.push_back(v1::AnomalyService::NewStub(channel));
  }
  return stubs;
}

double Quantile(std::vector<float>& values, double q) {
  if (values.empty()) return 0;
  const size_t k =
      std::min(values.size() - 1, static_cast<size_t>(q * values.size()));
  std::nth_element(values.begin(), values.begin() + k, values.end());
  return values[k];
}

// One pacing thread's share of the robots: those it alone creates,
// advances and deletes the calls of, and what their finished streams
// counted. The thread holds mu while it ticks; the interval reports take
// it to read.
struct Pacer {
  std::mutex mu;
  std::vector<Robot*> robots;  // robot k is the run's robot g + k * threads
  Totals totals;
  TickLateness lateness;
};

// Adds `from`'s counters, latencies and examples to `into`.
void Merge(Totals& from, Totals& into) {
  LoadReport& a = into.report;
  const LoadReport& b = from.report;
  for (auto field :
       {&LoadReport::observations_sent, &LoadReport::requests_sent,
        &LoadReport::raw_samples_sent, &LoadReport::observations_answered,
        &LoadReport::episodes_started, &LoadReport::episodes_completed,
        &LoadReport::request_errors, &LoadReport::stream_errors,
        &LoadReport::skipped_ticks, &LoadReport::late_ticks,
        &LoadReport::reconnects, &LoadReport::resumed,
        &LoadReport::resume_refused, &LoadReport::reconnects_checked,
        &LoadReport::reconnect_failures}) {
    a.*field += b.*field;
  }
  for (const std::string& e : b.error_examples) into.AddExample(e);
  into.latencies.insert(into.latencies.end(), from.latencies.begin(),
                        from.latencies.end());
}

// Pacing thread g of `threads` over a run of `robots` robots: robot i of
// the run is due at t0 + (i + n * robots) / (robots * rate) for n = 0, 1,
// ... (so that starts spread over the first period), until `end`. In
// closed loop every robot is ticked once a millisecond instead (a tick
// only opens the next stream; the answers drive the writes).
void Pace(Pacer& p, int g, int threads, int robots, double rate, bool closed,
          Clock::time_point t0, Clock::time_point end) {
  using Seconds = std::chrono::duration<double>;
  const size_t m = p.robots.size();
  if (m == 0) return;
  const auto slot = std::chrono::duration_cast<Clock::duration>(
      Seconds(1.0 / (rate * robots)));
  const auto period =
      std::chrono::duration_cast<Clock::duration>(Seconds(1.0 / rate));
  const auto due_of = [&](uint64_t j) {
    return t0 + static_cast<int64_t>((j / m) * robots + g + (j % m) * threads) *
                    slot;
  };
  uint64_t j = 0;
  Clock::time_point now = Clock::now();
  while (now < end) {
    if (closed) {
      {
        std::lock_guard<std::mutex> lock(p.mu);
        for (Robot* r : p.robots) r->Tick(p.totals, now);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
      now = Clock::now();
      continue;
    }
    {
      std::lock_guard<std::mutex> lock(p.mu);
      for (Clock::time_point due = due_of(j); due <= now && now < end;
           due = due_of(j)) {
        const Clock::duration late = now - due;
        p.lateness.Add(Seconds(late).count());
        if (late > period) ++p.totals.report.late_ticks;
        p.robots[j % m]->Tick(p.totals, now);
        ++j;
        now = Clock::now();
      }
    }
    std::this_thread::sleep_until(std::min(due_of(j), end));
    now = Clock::now();
  }
}

// The figures of the interval that ends `now`, from every pacer (each
// locked in turn).
LoadInterval Interval(std::vector<std::unique_ptr<Pacer>>& pacers,
                      const MixClients* mix, Clock::time_point t0,
                      Clock::time_point last, Clock::time_point now) {
  LoadInterval interval;
  interval.t_seconds = std::chrono::duration<double>(now - t0).count();
  interval.seconds = std::chrono::duration<double>(now - last).count();
  std::vector<float> latencies;
  for (auto& p : pacers) {
    std::lock_guard<std::mutex> lock(p->mu);
    Totals& totals = p->totals;
    latencies.insert(latencies.end(), totals.interval.begin(),
                     totals.interval.end());
    totals.interval.clear();
    interval.request_errors += totals.report.request_errors;
    interval.skipped_ticks += totals.report.skipped_ticks;
    for (Robot* r : p->robots) {
      r->TakeInterval(&latencies, &interval.request_errors,
                      &interval.skipped_ticks);
      interval.open_streams += r->open();
    }
    interval.episodes_completed += totals.report.episodes_completed;
    interval.stream_errors += totals.report.stream_errors;
    interval.late_ticks += totals.report.late_ticks;
    interval.reconnects += totals.report.reconnects;
    interval.reconnect_failures += totals.report.reconnect_failures;
  }
  interval.answered = latencies.size();
  interval.latency_p50_seconds = Quantile(latencies, 0.5);
  interval.latency_p99_seconds = Quantile(latencies, 0.99);
  interval.latency_max_seconds = Quantile(latencies, 1.0);
  if (mix != nullptr) interval.mix = mix->report();
  return interval;
}

// The run over prepared streams, ticking each robot `rate` times a second.
absl::StatusOr<LoadReport> Run(const std::string& target,
                               const std::vector<Episode>& episodes,
                               const std::vector<EpisodeStream>& requests,
                               double rate, const LoadOptions& options) {
  auto stubs = ConnectStubs(target, options);
  if (!stubs.ok()) return stubs.status();

  MixOptions mix_options = options.mix;
  mix_options.idle_clients = MixCount(options.robots, options.idle_fraction);
  mix_options.misbehaving_clients =
      MixCount(options.robots, options.misbehave_fraction);
  mix_options.model_set = options.model_set;
  mix_options.engines = options.engines;
  mix_options.security = options.security;
  std::unique_ptr<MixClients> mix;
  if (mix_options.idle_clients + mix_options.misbehaving_clients > 0) {
    mix = std::make_unique<MixClients>(target, &episodes, mix_options);
  }
  const int streaming = options.robots - mix_options.idle_clients -
                        mix_options.misbehaving_clients;
  // Reconnecting robots spread evenly among the others.
  const int reconnecting =
      std::min(streaming, MixCount(options.robots, options.reconnect_fraction));

  std::atomic<bool> measuring{true};
  std::vector<Robot> robots;
  robots.reserve(streaming);
  for (int i = 0; i < streaming; ++i) {
    const bool reconnects =
        static_cast<int64_t>(i + 1) * reconnecting / streaming >
        static_cast<int64_t>(i) * reconnecting / streaming;
    robots.emplace_back(i, (*stubs)[i % stubs->size()].get(), &requests,
                        &measuring, options.max_queued_writes,
                        options.in_flight, reconnects, options.resume);
  }
  const int threads = std::min(options.pacing_threads, streaming);
  std::vector<std::unique_ptr<Pacer>> pacers;
  for (int g = 0; g < threads; ++g) {
    pacers.push_back(std::make_unique<Pacer>());
    pacers.back()->totals.causes.resize(requests.size());
  }
  for (int i = 0; i < streaming; ++i) {
    pacers[i % threads]->robots.push_back(&robots[i]);
  }
  if (options.on_start) options.on_start();
  if (mix != nullptr) mix->Start();
  using Seconds = std::chrono::duration<double>;
  const Clock::time_point t0 = Clock::now();
  const Clock::time_point end =
      t0 + std::chrono::duration_cast<Clock::duration>(
               Seconds(options.duration_seconds));
  std::vector<std::thread> pacing;
  for (int g = 0; g < threads; ++g) {
    pacing.emplace_back([&, g] {
      Pace(*pacers[g], g, threads, streaming, rate, options.in_flight > 0, t0,
           end);
    });
  }
  if (options.report_every_seconds > 0) {
    const auto every = std::chrono::duration_cast<Clock::duration>(
        Seconds(options.report_every_seconds));
    Clock::time_point last = t0;
    for (Clock::time_point next = t0 + every; next <= end; next += every) {
      std::this_thread::sleep_until(next);
      const Clock::time_point now = Clock::now();
      const LoadInterval interval = Interval(pacers, mix.get(), t0, last, now);
      last = now;
      if (options.on_interval) options.on_interval(interval);
    }
  }
  for (std::thread& t : pacing) t.join();
  const double elapsed = Seconds(Clock::now() - t0).count();
  measuring.store(false);
  Totals totals;
  for (const Robot& r : robots) totals.report.open_streams_at_end += r.open();
  if (options.on_end) options.on_end(totals.report.open_streams_at_end);

  if (mix != nullptr) mix->Stop();
  for (Robot& r : robots) r.Cancel();
  TickLateness lateness;
  for (auto& p : pacers) {
    for (Robot* r : p->robots) {
      while (r->open()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
      r->Finish(p->totals);
    }
    Merge(p->totals, totals);
    lateness.Merge(p->lateness);
  }
  if (mix != nullptr) totals.report.mix = mix->report();
  LoadReport report = std::move(totals.report);
  report.elapsed_seconds = elapsed;
  report.observations_per_second = report.observations_answered / elapsed;
  report.latency_p50_seconds = Quantile(totals.latencies, 0.5);
  report.latency_p99_seconds = Quantile(totals.latencies, 0.99);
  report.latency_max_seconds = Quantile(totals.latencies, 1.0);
  report.ticks = lateness.count();
  report.tick_lateness_p50_seconds = lateness.Quantile(0.5);
  report.tick_lateness_p99_seconds = lateness.Quantile(0.99);
  report.tick_lateness_max_seconds = lateness.max_seconds();
  return report;
}

EpisodeRequestOptions RequestOptions(const LoadOptions& options) {
  EpisodeRequestOptions request_options;
  request_options.model_set = options.model_set;
  request_options.engines = options.engines;
  request_options.raw_batch_seconds = options.raw_batch_seconds;
  return request_options;
}

}  // namespace

absl::StatusOr<LoadReport> RunLoad(const std::string& target,
                                   const std::vector<Episode>& episodes,
                                   const LoadOptions& options) {
  absl::Status valid = ValidateOptions(episodes, options);
  if (!valid.ok()) return valid;
  const EpisodeRequestOptions request_options = RequestOptions(options);
  std::vector<EpisodeStream> requests;
  for (const Episode& e : episodes) {
    requests.push_back({EpisodeRequests(e, request_options), {}});
  }
  return Run(target, episodes, requests, options.rate_hz, options);
}

absl::StatusOr<LoadReport> RunRawLoad(
    const std::string& target, const std::vector<Episode>& episodes,
    const std::vector<std::vector<v1::RawSample>>& raw,
    const LoadOptions& options) {
  absl::Status valid = ValidateOptions(episodes, options);
  if (!valid.ok()) return valid;
  if (raw.size() != episodes.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("RunRawLoad: ", raw.size(), " raw streams for ",
                     episodes.size(), " episodes"));
  }
  if (options.reconnect_fraction > 0) {
    return absl::InvalidArgumentError(
        "RunRawLoad: reconnect_fraction is for the fused load only");
  }
  if (options.in_flight > 0) {
    return absl::InvalidArgumentError(
        "RunRawLoad: in_flight (the closed loop) is for the fused load only");
  }
  const EpisodeRequestOptions request_options = RequestOptions(options);
  std::vector<EpisodeStream> requests;
  for (size_t i = 0; i < episodes.size(); ++i) {
    requests.push_back(
        Timed(RawEpisodeRequests(episodes[i], raw[i], request_options)));
  }
  return Run(target, episodes, requests, options.raw_check_hz, options);
}

}  // namespace wentwrong::client
