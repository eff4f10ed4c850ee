#include "clients/cpp/resilient_stream.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "clients/cpp/episode_requests.h"

namespace wentwrong::client {
namespace {

using Clock = std::chrono::steady_clock;

// Attempt's *pushback_ms when the server said not to retry.
constexpr int64_t kNoRetry = -2;

absl::Status CheckOptions(const RetryOptions& o, double deadline_s) {
  auto bad = [](const std::string& what) {
    return absl::InvalidArgumentError(absl::StrCat("RetryOptions.", what));
  };
  if (o.targets.empty()) return bad("targets: at least one HOST:PORT needed");
  for (size_t i = 0; i < o.targets.size(); ++i) {
    if (o.targets[i].empty()) {
      return bad(absl::StrCat("targets[", i, "]: empty"));
    }
  }
  if (o.max_attempts < 1) {
    return bad(absl::StrCat("max_attempts: ", o.max_attempts, " is not >= 1"));
  }
  if (!std::isfinite(o.initial_backoff_s) || o.initial_backoff_s < 0) {
    return bad(absl::StrCat("initial_backoff_s: ", o.initial_backoff_s,
                            " is not >= 0"));
  }
  if (!std::isfinite(o.max_backoff_s) || o.max_backoff_s < 0) {
    return bad(
        absl::StrCat("max_backoff_s: ", o.max_backoff_s, " is not >= 0"));
  }
  if (!std::isfinite(o.multiplier) || o.multiplier < 1) {
    return bad(absl::StrCat("multiplier: ", o.multiplier, " is not >= 1"));
  }
  if (!(o.jitter >= 0 && o.jitter <= 1)) {
    return bad(absl::StrCat("jitter: ", o.jitter, " is not in 0..1"));
  }
  if (!std::isfinite(o.connect_timeout_s) || o.connect_timeout_s <= 0) {
    return bad(absl::StrCat("connect_timeout_s: ", o.connect_timeout_s,
                            " is not > 0"));
  }
  if (o.max_kept_requests == 0) return bad("max_kept_requests: must be > 0");
  if (!std::isfinite(deadline_s) || deadline_s < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("deadline: ", deadline_s, " is not >= 0"));
  }
  return absl::OkStatus();
}

// What gRPC says when the transport, not the server, ended a stream.
bool LooksLikeBrokenTransport(const std::string& message) {
  static const char* const kSigns[] = {"RST_STREAM",
                                       "Stream removed",
                                       "stream reset",
                                       "Socket closed",
                                       "Connection reset",
                                       "Broken pipe",
                                       "GOAWAY",
                                       "Stream refused",
                                       "Connection aborted",
                                       "failed to connect",
                                       "Transport closed"};
  for (const char* sign : kSigns) {
    if (absl::StrContains(message, sign)) return true;
  }
  return false;
}

}  // namespace

bool IsRetryable(const grpc::Status& status) {
  switch (status.error_code()) {
    case grpc::StatusCode::UNAVAILABLE:
      return true;
    case grpc::StatusCode::INTERNAL:
    case grpc::StatusCode::UNKNOWN:
      return LooksLikeBrokenTransport(status.error_message());
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return !absl::StartsWith(status.error_message(), "idle for ");
    default:
      return false;
  }
}

// ---------------------------------------------------------------------------
// ResilientStream

absl::StatusOr<std::unique_ptr<ResilientStream>> ResilientStream::Open(
    RetryOptions options, AnswerCallback answer, double deadline_s) {
  absl::Status valid = CheckOptions(options, deadline_s);
  if (!valid.ok()) return valid;
  std::unique_ptr<ResilientStream> stream(
      new ResilientStream(std::move(options), std::move(answer), deadline_s));
  stream->thread_ = std::thread([s = stream.get()] { s->Run(); });
  return stream;
}

ResilientStream::ResilientStream(RetryOptions options, AnswerCallback answer,
                                 double deadline_s)
    : options_(std::move(options)),
      answer_(std::move(answer)),
      deadline_(deadline_s > 0
                    ? std::optional<std::chrono::system_clock::time_point>(
                          std::chrono::system_clock::now() +
                          std::chrono::duration_cast<
                              std::chrono::system_clock::duration>(
                              std::chrono::duration<double>(deadline_s)))
                    : std::nullopt),
      rng_(options_.seed != 0 ? options_.seed : std::random_device{}()) {}

ResilientStream::~ResilientStream() {
  bool finishing;
  {
    std::lock_guard<std::mutex> lock(mu_);
    finishing = finishing_;
  }
  if (!finishing) Cancel();
  if (thread_.joinable()) thread_.join();
}

absl::Status ResilientStream::Send(v1::EpisodeRequest request) {
  std::lock_guard<std::mutex> lock(mu_);
  if (done_ && !result_.status.ok()) return ToAbslStatus(result_.status);
  if (finishing_ || cancelled_ || done_) {
    return absl::FailedPreconditionError(
        "ResilientStream::Send after Finish, Cancel or the episode's end");
  }
  if (sent_ == 0 && !request.has_start()) {
    return absl::InvalidArgumentError(
        absl::StrCat("ResilientStream::Send: the first request (seq ",
                     request.seq(), ") is not Start"));
  }
  kept_.push_back(std::move(request));
  ++sent_;
  Evict();
  cv_.notify_all();
  return absl::OkStatus();
}

ResilientStream::Result ResilientStream::Finish() {
  {
    std::unique_lock<std::mutex> lock(mu_);
    finishing_ = true;
    cv_.notify_all();
    cv_.wait(lock,
             [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return done_; });
  }
  if (thread_.joinable()) thread_.join();
  std::lock_guard<std::mutex> lock(mu_);
  return result_;
}

bool ResilientStream::WaitUntilDone(Clock::time_point until) {
  std::unique_lock<std::mutex> lock(mu_);
  return cv_.wait_until(
      lock, until,
      [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return done_; });
}

void ResilientStream::Cancel() {
  std::lock_guard<std::mutex> lock(mu_);
  cancelled_ = true;
  if (context_ != nullptr) context_->TryCancel();
  cv_.notify_all();
}

void ResilientStream::Evict() {
  while (kept_.size() > options_.max_kept_requests && kept_base_ < next_) {
    kept_.pop_front();
    ++kept_base_;
  }
}

double ResilientStream::Backoff(int retry) {
  double wait = options_.initial_backoff_s *
                std::pow(options_.multiplier, std::max(0, retry - 1));
  wait = std::min(wait, options_.max_backoff_s);
  std::uniform_real_distribution<double> factor(1 - options_.jitter,
                                                1 + options_.jitter);
  return wait * factor(rng_);
}

bool ResilientStream::SleepFor(double seconds) {
  std::unique_lock<std::mutex> lock(mu_);
  return !cv_.wait_for(
      lock, std::chrono::duration<double>(seconds),
      [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return cancelled_; });
}

absl::StatusOr<std::shared_ptr<grpc::Channel>> ResilientStream::ChannelFor(
    const std::string& target) {
  std::shared_ptr<grpc::Channel>& channel = channels_[target];
  if (channel != nullptr) return channel;
  if (!options_.make_channel) {
    channel = MakeChannel(target, options_.max_message_bytes);
    return channel;
  }
  absl::StatusOr<std::shared_ptr<grpc::Channel>> made =
      options_.make_channel(target);
  if (!made.ok()) return made.status();
  if (*made == nullptr) {
    return absl::InternalError(
        absl::StrCat("RetryOptions.make_channel gave no channel for ", target));
  }
  channel = *std::move(made);
  return channel;
}

absl::Status ResilientStream::Connect(grpc::Channel& channel,
                                      const std::string& target) {
  const auto deadline =
      std::chrono::system_clock::now() +
      std::chrono::duration_cast<std::chrono::system_clock::duration>(
          std::chrono::duration<double>(options_.connect_timeout_s));
  grpc_connectivity_state state = channel.GetState(/*try_to_connect=*/true);
  while (state != GRPC_CHANNEL_READY) {
    if (state == GRPC_CHANNEL_TRANSIENT_FAILURE ||
        state == GRPC_CHANNEL_SHUTDOWN) {
      return absl::UnavailableError(
          absl::StrCat(target, ": cannot connect (connection failed)"));
    }
    if (!channel.WaitForStateChange(state, deadline)) {
      return absl::UnavailableError(absl::StrCat(
          target, ": no connection within ", options_.connect_timeout_s,
          " s (RetryOptions.connect_timeout_s)"));
    }
    state = channel.GetState(/*try_to_connect=*/true);
  }
  return absl::OkStatus();
}

void ResilientStream::Run() {
  std::vector<StreamAttempt> attempts;
  grpc::Status status;
  int64_t pushback_ms = -1;
  for (int attempt = 1; attempt <= options_.max_attempts; ++attempt) {
    double wait_s = 0;
    if (attempt > 1) {
      wait_s = Backoff(attempt - 1);
      if (pushback_ms >= 0) wait_s = std::max(wait_s, pushback_ms / 1000.0);
      if (deadline_.has_value() &&
          std::chrono::system_clock::now() +
                  std::chrono::duration_cast<
                      std::chrono::system_clock::duration>(
                      std::chrono::duration<double>(wait_s)) >=
              *deadline_) {
        status = grpc::Status(
            grpc::StatusCode::DEADLINE_EXCEEDED,
            absl::StrCat("the episode's deadline passes before attempt ",
                         attempt, " could start; the last attempt ended: ",
                         status.error_message()));
        break;
      }
      if (!SleepFor(wait_s)) {
        status = grpc::Status(grpc::StatusCode::CANCELLED, "cancelled");
        break;
      }
    }
    const std::string& target =
        options_.targets[(attempt - 1) % options_.targets.size()];
    const uint64_t answers_before = answers_;
    pushback_ms = -1;
    status = Attempt(target, attempt, &pushback_ms);
    attempts.push_back(
        StreamAttempt{target, status, wait_s, answers_ - answers_before});
    if (status.ok()) break;
    bool cancelled;
    bool dropped;
    {
      std::lock_guard<std::mutex> lock(mu_);
      cancelled = cancelled_;
      dropped = kept_base_ > 0;
    }
    if (cancelled) {
      status = grpc::Status(grpc::StatusCode::CANCELLED, "cancelled");
      break;
    }
    if (!IsRetryable(status) || pushback_ms == kNoRetry) break;
    if (deadline_.has_value() &&
        std::chrono::system_clock::now() >= *deadline_) {
      break;
    }
    if (dropped) {
      status = grpc::Status(
          status.error_code(),
          absl::StrCat("cannot resume: more than ", options_.max_kept_requests,
                       " requests were sent (RetryOptions.max_kept_requests) "
                       "and the oldest are no longer kept; the stream ended: ",
                       status.error_message()));
      break;
    }
    if (attempt == options_.max_attempts) {
      status = grpc::Status(
          status.error_code(),
          absl::StrCat("gave up after ", attempt,
                       " attempts (RetryOptions.max_attempts); the last "
                       "ended: ",
                       status.error_message()));
    }
  }
  std::lock_guard<std::mutex> lock(mu_);
  result_.status = status;
  result_.attempts = std::move(attempts);
  result_.answers = answers_;
  result_.requests_sent = sent_;
  result_.requests_written = written_;
  done_ = true;
  cv_.notify_all();
}

grpc::Status ResilientStream::Attempt(const std::string& target, int attempt,
                                      int64_t* pushback_ms) {
  absl::StatusOr<std::shared_ptr<grpc::Channel>> made = ChannelFor(target);
  if (!made.ok()) {
    return grpc::Status(static_cast<grpc::StatusCode>(made.status().code()),
                        std::string(made.status().message()));
  }
  const std::shared_ptr<grpc::Channel> channel = *std::move(made);
  absl::Status connected = Connect(*channel, target);
  if (!connected.ok()) {
    return grpc::Status(grpc::StatusCode::UNAVAILABLE,
                        std::string(connected.message()));
  }
  grpc::ClientContext context;
  if (deadline_.has_value()) context.set_deadline(*deadline_);
  // After a SessionInfo, every attempt resumes: the Start says what the
  // client has (Run made sure the Start is still kept).
  std::optional<v1::EpisodeRequest> resumed_start;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (cancelled_) {
      return grpc::Status(grpc::StatusCode::CANCELLED, "cancelled");
    }
    context_ = &context;
    next_ = 0;
    if (have_session_ && kept_base_ == 0 && !kept_.empty()) {
      resumed_start = kept_.front();
      v1::Resume* resume =
          resumed_start->mutable_start()->mutable_options()->mutable_resume();
      resume->set_answers_received(answers_);
      resume->set_model_version(model_version_);
    }
  }
  std::unique_ptr<v1::AnomalyService::Stub> stub =
      v1::AnomalyService::NewStub(channel);
  std::unique_ptr<
      grpc::ClientReaderWriter<v1::EpisodeRequest, v1::EpisodeResponse>>
      stream = stub->StreamEpisode(&context);
  bool over = false;
  std::thread writer([&] {
    WriteLoop(stream.get(), resumed_start ? &*resumed_start : nullptr, &over);
  });
  v1::EpisodeResponse response;
  while (stream->Read(&response)) {
    if (response.has_session()) {
      // A resumed stream's SessionInfo repeats the first one's.
      if (have_session_) continue;
      have_session_ = true;
      model_version_ = response.session().model_version();
    } else {
      ++answers_;
    }
    if (answer_) answer_(response, attempt);
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    over = true;
    cv_.notify_all();
  }
  writer.join();
  grpc::Status status = stream->Finish();
  const auto& trailers = context.GetServerTrailingMetadata();
  auto hint = trailers.find(kRetryPushbackKey);
  if (hint != trailers.end()) {
    // As gRPC's retry policy reads it: a negative or unreadable hint says
    // not to retry.
    int64_t ms = 0;
    *pushback_ms =
        absl::SimpleAtoi(
            absl::string_view(hint->second.data(), hint->second.size()), &ms) &&
                ms >= 0
            ? ms
            : kNoRetry;
  }
  std::lock_guard<std::mutex> lock(mu_);
  context_ = nullptr;
  return status;
}

void ResilientStream::WriteLoop(
    grpc::ClientReaderWriter<v1::EpisodeRequest, v1::EpisodeResponse>* stream,
    const v1::EpisodeRequest* resumed_start, const bool* attempt_over) {
  while (true) {
    const v1::EpisodeRequest* request;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
        return *attempt_over || cancelled_ || next_ < sent_ || finishing_;
      });
      if (*attempt_over || cancelled_) return;
      if (next_ >= sent_) {  // finishing, and everything is written
        lock.unlock();
        stream->WritesDone();
        return;
      }
      if (next_ < kept_base_) return;  // dropped: this stream cannot resume
      // Safe outside mu_: only requests before next_ are dropped, and
      // deque references survive push_back and pop_front of others.
      request = next_ == 0 && resumed_start != nullptr
                    ? resumed_start
                    : &kept_[next_ - kept_base_];
    }
    if (!stream->Write(*request)) return;
    std::lock_guard<std::mutex> lock(mu_);
    ++next_;
    written_ = std::max(written_, next_);
    Evict();
  }
}

// ---------------------------------------------------------------------------
// StreamEpisodeResilient

absl::StatusOr<ResilientAnswers> StreamEpisodeResilient(
    const std::vector<v1::EpisodeRequest>& requests,
    const StreamOptions& stream_options, const RetryOptions& retry_options,
    const ResilientStream::AnswerCallback& on_answer) {
  if (requests.empty()) {
    return absl::InvalidArgumentError("StreamEpisodeResilient: no requests");
  }
  if (!requests.front().has_start()) {
    return absl::InvalidArgumentError(
        absl::StrCat("StreamEpisodeResilient: the first request (seq ",
                     requests.front().seq(), ") is not Start"));
  }
  if (!std::isfinite(stream_options.speed) || stream_options.speed <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("StreamOptions.speed: ", stream_options.speed,
                     " is not a positive number"));
  }
  ResilientAnswers out;
  EpisodeAnswers& answers = out.answers;
  // Written by the stream's thread only; read here after Finish.
  auto collect = [&](const v1::EpisodeResponse& response, int attempt) {
    answers.last_answered_seq =
        std::max<uint64_t>(answers.last_answered_seq, response.seq());
    switch (response.kind_case()) {
      case v1::EpisodeResponse::kSession:
        answers.has_session = true;
        answers.session = response.session();
        break;
      case v1::EpisodeResponse::kStep:
        ++answers.steps_answered;
        if (stream_options.keep_steps) answers.steps.push_back(response.step());
        break;
      case v1::EpisodeResponse::kIdentification:
        answers.identifications.push_back(response.identification());
        break;
      case v1::EpisodeResponse::kError:
        answers.errors.push_back(response);
        break;
      case v1::EpisodeResponse::KIND_NOT_SET:
        break;
    }
    if (on_answer) on_answer(response, attempt);
  };
  absl::StatusOr<std::unique_ptr<ResilientStream>> stream =
      ResilientStream::Open(retry_options, collect,
                            stream_options.deadline_seconds);
  if (!stream.ok()) return stream.status();
  RealtimePacer pacer(stream_options.speed);
  for (const v1::EpisodeRequest& request : requests) {
    const std::optional<Clock::time_point> due =
        stream_options.realtime ? pacer.Due(request) : std::nullopt;
    if (due.has_value() && (*stream)->WaitUntilDone(*due)) break;
    if (!(*stream)->Send(request).ok()) break;  // it failed for good
  }
  ResilientStream::Result result = (*stream)->Finish();
  answers.status = result.status;
  answers.requests_written = result.requests_written;
  out.attempts = std::move(result.attempts);
  return out;
}

}  // namespace wentwrong::client
