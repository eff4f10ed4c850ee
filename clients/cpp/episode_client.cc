#include "clients/cpp/episode_client.h"

#include <chrono>
#include <cmath>
#include <condition_variable>
#include <fstream>
#include <mutex>
#include <optional>
#include <sstream>
#include <thread>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "clients/cpp/episode_requests.h"
#include "grpcpp/support/client_interceptor.h"

namespace wentwrong::client {
namespace {

using Clock = std::chrono::steady_clock;
using Stream =
    grpc::ClientReaderWriterInterface<v1::EpisodeRequest, v1::EpisodeResponse>;

// Lets the reader wake the writer from its pacing sleep.
class StopFlag {
 public:
  void Stop() {
    std::lock_guard<std::mutex> lock(mu_);
    stopped_ = true;
    cv_.notify_all();
  }
  // Sleeps until `when`; false when stopped first.
  bool SleepUntil(Clock::time_point when) {
    std::unique_lock<std::mutex> lock(mu_);
    return !cv_.wait_until(lock, when, [this] { return stopped_; });
  }
  bool stopped() {
    std::lock_guard<std::mutex> lock(mu_);
    return stopped_;
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  bool stopped_ = false;
};

// Writes every request (paced when asked), then half-closes. Returns how
// many were written; stops early when a write fails or `stop` is set.
uint64_t WriteAll(Stream& stream,
                  const std::vector<v1::EpisodeRequest>& requests,
                  const StreamOptions& options, StopFlag& stop) {
  uint64_t written = 0;
  RealtimePacer pacer(options.speed);
  for (const v1::EpisodeRequest& request : requests) {
    const std::optional<Clock::time_point> due =
        options.realtime ? pacer.Due(request) : std::nullopt;
    if (due.has_value()) {
      if (!stop.SleepUntil(*due)) return written;
    } else if (stop.stopped()) {
      return written;
    }
    if (!stream.Write(request)) return written;
    ++written;
  }
  stream.WritesDone();
  return written;
}

void Collect(v1::EpisodeResponse& response, const StreamOptions& options,
             EpisodeAnswers& answers) {
  answers.last_answered_seq =
      std::max<uint64_t>(answers.last_answered_seq, response.seq());
  switch (response.kind_case()) {
    case v1::EpisodeResponse::kSession:
      answers.has_session = true;
      answers.session = std::move(*response.mutable_session());
      break;
    case v1::EpisodeResponse::kStep:
      ++answers.steps_answered;
      if (options.keep_steps) {
        answers.steps.push_back(std::move(*response.mutable_step()));
      }
      break;
    case v1::EpisodeResponse::kIdentification:
      answers.identifications.push_back(
          std::move(*response.mutable_identification()));
      break;
    case v1::EpisodeResponse::kError:
      answers.errors.push_back(std::move(response));
      break;
    case v1::EpisodeResponse::KIND_NOT_SET:
      break;
  }
}

absl::Status Validate(const std::vector<v1::EpisodeRequest>& requests,
                      const StreamOptions& options) {
  if (requests.empty()) {
    return absl::InvalidArgumentError("StreamEpisode: no requests");
  }
  if (!requests.front().has_start()) {
    return absl::InvalidArgumentError(
        absl::StrCat("StreamEpisode: the first request (seq ",
                     requests.front().seq(), ") is not Start"));
  }
  if (!std::isfinite(options.speed) || options.speed <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "StreamOptions.speed: ", options.speed, " is not a positive number"));
  }
  if (!std::isfinite(options.deadline_seconds) ||
      options.deadline_seconds < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "StreamOptions.deadline_seconds: ", options.deadline_seconds,
        " is not >= 0"));
  }
  return absl::OkStatus();
}

const v1::Identification* FindTrigger(
    const std::vector<v1::Identification>& identifications,
    v1::Identification::Trigger trigger) {
  for (const v1::Identification& identification : identifications) {
    if (identification.trigger() == trigger) return &identification;
  }
  return nullptr;
}

}  // namespace

const v1::Identification* EpisodeAnswers::final_identification() const {
  return FindTrigger(identifications, v1::Identification::TRIGGER_END);
}

const v1::Identification* EpisodeAnswers::detection_identification() const {
  return FindTrigger(identifications, v1::Identification::TRIGGER_DETECTION);
}

absl::StatusOr<EpisodeAnswers> StreamEpisode(
    v1::AnomalyService::StubInterface& stub,
    const std::vector<v1::EpisodeRequest>& requests,
    const StreamOptions& options) {
  absl::Status valid = Validate(requests, options);
  if (!valid.ok()) return valid;

  grpc::ClientContext context;
  if (options.deadline_seconds > 0) {
    context.set_deadline(
        std::chrono::system_clock::now() +
        std::chrono::duration_cast<std::chrono::system_clock::duration>(
            std::chrono::duration<double>(options.deadline_seconds)));
  }
  std::unique_ptr<Stream> stream = stub.StreamEpisode(&context);
  EpisodeAnswers answers;
  StopFlag stop;
  uint64_t written = 0;
  std::thread writer(
      [&] { written = WriteAll(*stream, requests, options, stop); });
  v1::EpisodeResponse response;
  while (stream->Read(&response)) {
    Collect(response, options, answers);
    response.Clear();
  }
  // The server closed the stream (or it broke): stop writing, then wait
  // for its status.
  stop.Stop();
  writer.join();
  answers.requests_written = written;
  answers.status = stream->Finish();
  return answers;
}

absl::Status ToAbslStatus(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()),
                      status.error_message());
}

std::shared_ptr<grpc::Channel> MakeChannel(const std::string& target,
                                           int max_message_bytes) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(max_message_bytes);
  args.SetMaxSendMessageSize(max_message_bytes);
  return grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(),
                                   args);
}

namespace {

// Adds `authorization: Bearer <token>` to every call's initial metadata.
class TokenInterceptor final : public grpc::experimental::Interceptor {
 public:
  explicit TokenInterceptor(const std::string* header) : header_(header) {}
  void Intercept(
      grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::
                PRE_SEND_INITIAL_METADATA)) {
      methods->GetSendInitialMetadata()->emplace("authorization", *header_);
    }
    methods->Proceed();
  }

 private:
  const std::string* const header_;
};

class TokenInterceptorFactory final
    : public grpc::experimental::ClientInterceptorFactoryInterface {
 public:
  explicit TokenInterceptorFactory(const std::string& token)
      : header_("Bearer " + token) {}
  grpc::experimental::Interceptor* CreateClientInterceptor(
      grpc::experimental::ClientRpcInfo*) override {
    return new TokenInterceptor(&header_);
  }

 private:
  const std::string header_;  // lives as long as the channel
};

absl::StatusOr<std::string> ReadPem(const std::string& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  if (in) text << in.rdbuf();
  if (!in || in.bad() || text.str().empty()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s %s: cannot be read or is empty", what, path));
  }
  return text.str();
}

}  // namespace

absl::StatusOr<std::string> ReadTokenFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::InvalidArgumentError(
        absl::StrFormat("token file %s: cannot be read", path));
  }
  std::stringstream text;
  text << in.rdbuf();
  const std::string token(absl::StripAsciiWhitespace(text.str()));
  if (token.empty()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("token file %s: is empty", path));
  }
  if (token.find_first_of(" \t\r\n") != std::string::npos) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "token file %s: holds more than one word (want the token alone)",
        path));
  }
  return token;
}

absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(
    const std::string& target, const ChannelSecurity& security,
    int max_message_bytes, grpc::ChannelArguments args) {
  args.SetMaxReceiveMessageSize(max_message_bytes);
  args.SetMaxSendMessageSize(max_message_bytes);
  std::shared_ptr<grpc::ChannelCredentials> credentials =
      grpc::InsecureChannelCredentials();
  if (security.tls_cert.empty() != security.tls_key.empty()) {
    return absl::InvalidArgumentError(
        "a client certificate needs its key and a key its certificate "
        "(--tls-cert and --tls-key together)");
  }
  if (security.tls()) {
    grpc::SslCredentialsOptions ssl;
    if (!security.tls_ca.empty()) {
      absl::StatusOr<std::string> ca = ReadPem(security.tls_ca, "--tls-ca");
      if (!ca.ok()) return ca.status();
      ssl.pem_root_certs = *std::move(ca);
    }
    if (!security.tls_cert.empty()) {
      absl::StatusOr<std::string> cert =
          ReadPem(security.tls_cert, "--tls-cert");
      if (!cert.ok()) return cert.status();
      absl::StatusOr<std::string> key = ReadPem(security.tls_key, "--tls-key");
      if (!key.ok()) return key.status();
      ssl.pem_cert_chain = *std::move(cert);
      ssl.pem_private_key = *std::move(key);
    }
    credentials = grpc::SslCredentials(ssl);
    if (!security.tls_server_name.empty()) {
      args.SetSslTargetNameOverride(security.tls_server_name);
    }
  }
  if (security.token.empty()) {
    return grpc::CreateCustomChannel(target, credentials, args);
  }
  std::vector<
      std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>>
      interceptors;
  interceptors.push_back(
      std::make_unique<TokenInterceptorFactory>(security.token));
  return grpc::experimental::CreateCustomChannelWithInterceptors(
      target, credentials, args, std::move(interceptors));
}

}  // namespace wentwrong::client
