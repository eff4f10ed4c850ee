#include "service/stream_reactor.h"

#include <algorithm>
#include <chrono>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_format.h"
#include "grpc/grpc.h"
#include "service/raw_messages.h"
#include "service/status_codes.h"

namespace wentwrong::service {
namespace {

int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

const char* KindName(const v1::EpisodeRequest& request) {
  switch (request.kind_case()) {
    case v1::EpisodeRequest::kStart:
      return "start";
    case v1::EpisodeRequest::kObservation:
      return "observation";
    case v1::EpisodeRequest::kRaw:
      return "raw sample";
    case v1::EpisodeRequest::kRawBatch:
      return "raw batch";
    case v1::EpisodeRequest::kPlan:
      return "plan";
    case v1::EpisodeRequest::kEnd:
      return "end";
    case v1::EpisodeRequest::KIND_NOT_SET:
      break;
  }
  return "a request without a kind";
}

}  // namespace

// ---------------------------------------------------------------------------
// StreamRegistry

StreamRegistry::StreamRegistry(double idle_timeout_s, int work_threads)
    : idle_timeout_s_(idle_timeout_s), work_(work_threads) {
  if (idle_timeout_s_ > 0) reaper_ = std::thread([this] { ReapLoop(); });
}

StreamRegistry::~StreamRegistry() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  changed_.notify_all();
  if (reaper_.joinable()) reaper_.join();
}

void StreamRegistry::Add(EpisodeReactor* reactor) {
  std::lock_guard<std::mutex> lock(mu_);
  reactors_.insert(reactor);
}

void StreamRegistry::Remove(EpisodeReactor* reactor) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    reactors_.erase(reactor);
  }
  changed_.notify_all();
}

size_t StreamRegistry::size() const {
  std::lock_guard<std::mutex> lock(mu_);
  return reactors_.size();
}

bool StreamRegistry::WaitEmpty(double timeout_s) {
  std::unique_lock<std::mutex> lock(mu_);
  return changed_.wait_for(
      lock, std::chrono::duration<double>(std::max(0.0, timeout_s)),
      [this]()
          ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return reactors_.empty(); });
}

size_t StreamRegistry::EndAll(const grpc::Status& status) {
  std::vector<EpisodeReactor*> live;
  {
    std::lock_guard<std::mutex> lock(mu_);
    live.assign(reactors_.begin(), reactors_.end());
    for (EpisodeReactor* reactor : live) reactor->Ref();
  }
  // Outside mu_, as in ReapLoop: OnDone takes it to unregister.
  for (EpisodeReactor* reactor : live) {
    reactor->EndWith(status);
    reactor->Unref();
  }
  return live.size();
}

void StreamRegistry::ReapLoop() {
  // Look four times per timeout, at most once per second.
  const auto period =
      std::chrono::duration<double>(std::clamp(idle_timeout_s_ / 4, 0.01, 1.0));
  const auto timeout_ns = static_cast<int64_t>(idle_timeout_s_ * 1e9);
  std::unique_lock<std::mutex> lock(mu_);
  while (!stop_) {
    changed_.wait_for(lock, period);
    if (stop_) break;
    // Hold a reference to each, so that none is deleted while it is
    // examined; examine them outside mu_ (OnDone takes it to unregister).
    std::vector<EpisodeReactor*> live(reactors_.begin(), reactors_.end());
    for (EpisodeReactor* reactor : live) reactor->Ref();
    lock.unlock();
    const int64_t cutoff_ns = NowNs() - timeout_ns;
    for (EpisodeReactor* reactor : live) {
      reactor->ExpireIfIdleSince(cutoff_ns);
      reactor->Unref();
    }
    lock.lock();
  }
}

// ---------------------------------------------------------------------------
// EpisodeReactor

EpisodeReactor::EpisodeReactor(grpc::CallbackServerContext* context,
                               ServiceCore* core, StreamRegistry* registry,
                               security::Principal principal,
                               security::Limits::Lease lease)
    : context_(context),
      core_(core),
      registry_(registry),
      principal_(std::move(principal)),
      observer_(core->NewRecording(principal_.name, "stream")),
      last_progress_ns_(NowNs()),
      lease_(std::move(lease)) {
  registry_->Add(this);
  std::lock_guard<std::mutex> lock(mu_);
  StartRead(&read_buffer_);  // reading_ starts true
}

EpisodeReactor::~EpisodeReactor() = default;

void EpisodeReactor::Unref() {
  if (refs_.fetch_sub(1) == 1) delete this;
}

void EpisodeReactor::Touch() { last_progress_ns_.store(NowNs()); }

void EpisodeReactor::OnReadDone(bool ok) {
  {
    // Every reaction locks mu_ first: gRPC hands the reactor between its
    // threads, and mu_ is what orders them (for people and for TSAN).
    std::unique_lock<std::mutex> lock(mu_);
    if (ok) Touch();
    if (finish_.has_value()) {  // ending already (idle, cancelled)
      reading_ = false;
      Pump(lock);
      return;
    }
  }
  std::optional<grpc::Status> finish;
  std::vector<v1::EpisodeResponse> answers;
  if (ok) {
    // Over a limit, the stream ends: the request is not handled.
    const size_t bytes = read_buffer_.Length();
    if (absl::Status charged = lease_.Charge(lease_.checks_bytes() ? bytes : 0);
        !charged.ok()) {
      finish = ToGrpcStatus(charged);
    } else if (!ParseBuffer(&read_buffer_, &request_)) {
      core_->metrics().MalformedMessage("StreamEpisode");
      finish = Malformed("wentwrong.v1.EpisodeRequest", bytes,
                         session_ == nullptr
                             ? "as the first request"
                             : absl::StrFormat("after seq %d", last_seq_));
    } else if ((session_ == nullptr &&
                request_.kind_case() == v1::EpisodeRequest::kStart) ||
               (session_ != nullptr &&
                request_.kind_case() == v1::EpisodeRequest::kEnd)) {
      Offload([this] {
        std::optional<grpc::Status> end;
        std::vector<v1::EpisodeResponse> made = Handle(&end);
        Deliver(std::move(made), std::move(end), false);
      });
      return;
    } else {
      answers = Handle(&finish);
      if (session_ != nullptr && session_->identification_deferred()) {
        Deliver(std::move(answers), std::move(finish), true);
        Offload([this] {
          std::vector<v1::EpisodeResponse> made;
          session_->TakeDeferred(&made);
          // The same request's answers, in two parts (as they are made).
          observer_->OnHandled(request_, made);
          Suppress(&made);
          Deliver(std::move(made), std::nullopt, false);
        });
        return;
      }
    }
  } else if (context_->IsCancelled()) {
    finish = grpc::Status(grpc::StatusCode::CANCELLED, "cancelled");
  } else {
    Offload([this] {
      std::optional<grpc::Status> end;
      std::vector<v1::EpisodeResponse> made = HandleHalfClose(&end);
      Deliver(std::move(made), std::move(end), false);
    });
    return;
  }
  Deliver(std::move(answers), std::move(finish), false);
}

void EpisodeReactor::Offload(std::function<void()> work) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    working_ = true;
  }
  // The work holds a reference, dropped when it is done (after mu_ is
  // released): the reactor outlives it whichever thread drops the last
  // one, and that drop orders the work's writes before the delete.
  Ref();
  registry_->work().Run([this, work = std::move(work)] {
    bool due = true;
    {
      std::unique_lock<std::mutex> lock(mu_);
      if (finish_.has_value()) {  // ending meanwhile: the work is not due
        working_ = false;
        reading_ = false;
        Pump(lock);
        due = false;
      }
    }
    if (due) work();
    Unref();
  });
}

void EpisodeReactor::Deliver(std::vector<v1::EpisodeResponse> answers,
                             std::optional<grpc::Status> finish,
                             bool then_work) {
  // Serialized outside mu_: the writes wait for nothing but the queue.
  std::vector<grpc::ByteBuffer> serialized(answers.size());
  for (size_t i = 0; i < answers.size(); ++i) {
    if (!SerializeBuffer(answers[i], &serialized[i]).ok()) {
      serialized.resize(i);
      finish = grpc::Status(grpc::StatusCode::INTERNAL,
                            "an answer could not be serialized");
      break;
    }
  }
  std::unique_lock<std::mutex> lock(mu_);
  working_ = then_work;
  if (!then_work) reading_ = false;
  if (!finish_.has_value()) {
    for (grpc::ByteBuffer& bytes : serialized) {
      queue_.emplace_back().Swap(&bytes);  // ByteBuffer has no move
    }
    if (finish.has_value()) {
      if (finish->error_code() == grpc::StatusCode::UNAVAILABLE &&
          core_->draining()) {
        AddRetryHint();
      }
      const grpc::StatusCode code = finish->error_code();
      RequestFinish(*std::move(finish), code == grpc::StatusCode::OK
                                            ? EpisodeOutcome::kIdentified
                                        : code == grpc::StatusCode::CANCELLED
                                            ? EpisodeOutcome::kCancelled
                                            : EpisodeOutcome::kError);
    }
  }
  Pump(lock);
}

std::vector<v1::EpisodeResponse> EpisodeReactor::Handle(
    std::optional<grpc::Status>* finish) {
  last_seq_ = request_.seq();
  if (session_ == nullptr) {
    if (request_.kind_case() != v1::EpisodeRequest::kStart) {
      *finish = grpc::Status(
          grpc::StatusCode::FAILED_PRECONDITION,
          absl::StrFormat("seq %d: the first request must be Start, got %s",
                          request_.seq(), KindName(request_)));
      return {};
    }
    std::vector<v1::EpisodeResponse> answers = HandleStart(finish);
    observer_->OnHandled(request_, answers);
    return answers;
  }
  std::vector<v1::EpisodeResponse> answers;
  session_->Handle(request_, &answers);
  observer_->OnHandled(request_, answers);
  Suppress(&answers);
  if (session_->ended()) *finish = grpc::Status::OK;
  return answers;
}

std::vector<v1::EpisodeResponse> EpisodeReactor::HandleStart(
    std::optional<grpc::Status>* finish) {
  std::vector<v1::EpisodeResponse> answers;
  const v1::Start& start = request_.start();
  const bool resume = start.options().has_resume();
  if (resume && start.options().resume().model_version().empty()) {
    *finish = grpc::Status(
        grpc::StatusCode::INVALID_ARGUMENT,
        absl::StrFormat("seq %d: start.options.resume.model_version is "
                        "required: the SessionInfo.model_version of the "
                        "stream being resumed",
                        request_.seq()));
    return answers;
  }
  absl::StatusOr<std::unique_ptr<Session>> session =
      core_->StartSession(start, observer_.get(), &slot_);
  if (!session.ok()) {
    *finish = ToGrpcStatus(session.status());
    return answers;
  }
  if (resume) {
    to_suppress_ = start.options().resume().answers_received();
    core_->metrics().StreamResumed();
  }
  session_ = *std::move(session);
  session_->set_defer_identification(!registry_->work().inline_only());
  v1::EpisodeResponse& info = answers.emplace_back();
  info.set_seq(request_.seq());
  *info.mutable_session() = session_->info();
  return answers;
}

void EpisodeReactor::Suppress(std::vector<v1::EpisodeResponse>* answers) {
  if (to_suppress_ == 0 || answers->empty()) return;
  const size_t n =
      static_cast<size_t>(std::min<uint64_t>(to_suppress_, answers->size()));
  answers->erase(answers->begin(), answers->begin() + n);
  to_suppress_ -= n;
  core_->metrics().AnswersSuppressed(n);
}

std::vector<v1::EpisodeResponse> EpisodeReactor::HandleHalfClose(
    std::optional<grpc::Status>* finish) {
  std::vector<v1::EpisodeResponse> answers;
  if (session_ == nullptr) {
    *finish = grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                           "the stream was closed before Start");
    return answers;
  }
  // A client that closes without End gets the answer End would have given.
  v1::EpisodeRequest end;
  end.set_seq(last_seq_ + 1);
  end.mutable_end();
  session_->Handle(end, &answers);
  observer_->OnHandled(end, answers);
  Suppress(&answers);
  *finish = grpc::Status::OK;
  return answers;
}

void EpisodeReactor::OnWriteDone(bool ok) {
  std::unique_lock<std::mutex> lock(mu_);
  if (ok) Touch();
  writing_ = false;
  if (!queue_.empty()) queue_.pop_front();
  if (!ok && (!finish_.has_value() || finish_->ok())) {
    // The stream broke: the rest cannot be written.
    finish_.reset();
    RequestFinish(grpc::Status(grpc::StatusCode::CANCELLED,
                               "the stream broke while writing"),
                  EpisodeOutcome::kCancelled);
  }
  Pump(lock);
}

void EpisodeReactor::OnCancel() {
  std::unique_lock<std::mutex> lock(mu_);
  RequestFinish(grpc::Status(grpc::StatusCode::CANCELLED, "cancelled"),
                EpisodeOutcome::kCancelled);
  Pump(lock);
}

void EpisodeReactor::ExpireIfIdleSince(int64_t cutoff_ns) {
  std::unique_lock<std::mutex> lock(mu_);
  if (finish_.has_value() || last_progress_ns_.load() > cutoff_ns) return;
  const std::string message = absl::StrFormat("idle for %g s (--idle-timeout)",
                                              registry_->idle_timeout_s());
  RequestFinish(grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, message),
                EpisodeOutcome::kIdle);
  // A write the client does not read would hold the stream forever, and
  // Finish's status would wait behind it: cancel the call with the status
  // instead (the transport sends it in trailers at once and drops the
  // answers not yet sent), so that the client, once it reads, is told
  // DEADLINE_EXCEEDED too, not CANCELLED as ServerContext::TryCancel would.
  if (writing_) {
    grpc_call_cancel_with_status(context_->c_call(),
                                 GRPC_STATUS_DEADLINE_EXCEEDED, message.c_str(),
                                 nullptr);
  }
  Pump(lock);
}

void EpisodeReactor::EndWith(const grpc::Status& status) {
  std::unique_lock<std::mutex> lock(mu_);
  if (finish_.has_value()) return;
  AddRetryHint();
  RequestFinish(status, EpisodeOutcome::kCancelled);
  Pump(lock);
}

void EpisodeReactor::AddRetryHint() {
  context_->AddTrailingMetadata(
      ServiceCore::kRetryPushbackKey,
      std::to_string(ServiceCore::kDrainRetryPushbackMs));
}

void EpisodeReactor::RequestFinish(grpc::Status status,
                                   EpisodeOutcome outcome) {
  if (finish_.has_value()) return;
  finish_ = std::move(status);
  outcome_ = outcome;
  input_done_ = true;
}

void EpisodeReactor::Pump(std::unique_lock<std::mutex>& lock) {
  if (finished_) return;
  const bool failing = finish_.has_value() && !finish_->ok();
  if (finish_.has_value() && !writing_ && !working_ &&
      (queue_.empty() || failing)) {
    finished_ = true;
    queue_.clear();
    // Under mu_: gRPC never runs a reaction inline in the call that starts
    // an operation, so OnDone cannot run (and delete us) inside Finish.
    Finish(*finish_);
    return;
  }
  if (!reading_ && !input_done_ && queue_.size() <= kMaxQueuedResponses) {
    reading_ = true;
    StartRead(&read_buffer_);
  }
  if (!writing_ && !queue_.empty() && !failing) {
    writing_ = true;
    // Safe outside mu_: nothing finishes the stream while writing_, and
    // deque references survive push_back.
    const grpc::ByteBuffer* next = &queue_.front();
    lock.unlock();
    StartWrite(next);
  }
}

void EpisodeReactor::OnDone() {
  EpisodeOutcome outcome;
  int code;
  std::string message;
  {
    // First, as in every reaction: orders this thread after the others.
    std::lock_guard<std::mutex> lock(mu_);
    outcome = outcome_;
    code = finish_.has_value() ? static_cast<int>(finish_->error_code())
                               : static_cast<int>(grpc::StatusCode::CANCELLED);
    if (finish_.has_value()) message = finish_->error_message();
  }
  // Before the registry forgets the stream: once a server counts a stream
  // gone (Server::open_streams), its place under the limits is free.
  lease_.Release();
  registry_->Remove(this);
  core_->metrics().EpisodeEnded(outcome);
  if (code != 0) core_->metrics().StreamError(code);
  session_.reset();
  // Handed to the store's queue whole, whatever the ending.
  observer_->Finish(outcome, code, message);
  slot_.Release();
  Unref();
}

}  // namespace wentwrong::service
