#include "clients/cli/replay_failover.h"

#include <cmath>
#include <memory>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "nlohmann/json.hpp"

namespace wentwrong::cli {

void AddRetryFlags(FlagSet& flags, RetryFlags* f) {
  flags.AddInt("max-attempts", &f->max_attempts,
               "streams tried per episode, the first included; a broken "
               "stream is resumed on the next --server target");
  flags.AddDouble("initial-backoff", &f->initial_backoff,
                  "seconds to wait before the first retry; doubled for each "
                  "later one, +-20 % jitter, at least the server's "
                  "grpc-retry-pushback-ms");
  flags.AddDouble("max-backoff", &f->max_backoff,
                  "the longest wait between attempts, seconds");
}

absl::StatusOr<client::RetryOptions> ToRetryOptions(const std::string& servers,
                                                    const RetryFlags& f,
                                                    double connect_timeout) {
  client::RetryOptions options;
  for (absl::string_view target : absl::StrSplit(servers, ',')) {
    if (target.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--server: an empty target in \"", servers, "\""));
    }
    options.targets.emplace_back(target);
  }
  if (f.max_attempts < 1 || f.max_attempts > 1000) {
    return absl::InvalidArgumentError("--max-attempts: must be 1 .. 1000");
  }
  if (!(f.initial_backoff >= 0 && f.initial_backoff <= 3600)) {
    return absl::InvalidArgumentError(
        "--initial-backoff: must be 0 .. 3600 seconds");
  }
  if (!(f.max_backoff >= f.initial_backoff && f.max_backoff <= 3600)) {
    return absl::InvalidArgumentError(
        "--max-backoff: must be --initial-backoff .. 3600 seconds");
  }
  options.max_attempts = static_cast<int>(f.max_attempts);
  options.initial_backoff_s = f.initial_backoff;
  options.max_backoff_s = f.max_backoff;
  options.connect_timeout_s = connect_timeout;
  return options;
}

// A JSON string literal of `s` (invalid UTF-8 replaced, never thrown on).
std::string JsonString(const std::string& s) {
  return nlohmann::json(s).dump(-1, ' ', false,
                                nlohmann::json::error_handler_t::replace);
}

absl::StatusOr<std::unique_ptr<AnswersLog>> AnswersLog::Open(
    const std::string& path) {
  std::FILE* file = std::fopen(path.c_str(), "w");
  if (file == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat("--answers-out: cannot write ", path));
  }
  return std::unique_ptr<AnswersLog>(new AnswersLog(file, path));
}

AnswersLog::~AnswersLog() { (void)Close(); }

void AnswersLog::Write(const std::string& episode_id,
                       const v1::EpisodeResponse& answer, int attempt) {
  std::string line = absl::StrCat("{\"episode\":", JsonString(episode_id),
                                  ",\"seq\":", answer.seq(), ",\"kind\":");
  switch (answer.kind_case()) {
    case v1::EpisodeResponse::kSession:
      absl::StrAppend(&line, "\"session\",\"model_version\":",
                      JsonString(answer.session().model_version()));
      break;
    case v1::EpisodeResponse::kStep:
      absl::StrAppend(&line, "\"step\",\"step\":", answer.step().step());
      break;
    case v1::EpisodeResponse::kIdentification: {
      const v1::Identification& id = answer.identification();
      absl::StrAppend(
          &line, "\"identification\",\"trigger\":",
          id.trigger() == v1::Identification::TRIGGER_END ? "\"end\""
                                                          : "\"detection\"",
          ",\"cause\":", JsonString(id.cause()), ",\"steps\":", id.steps());
      break;
    }
    case v1::EpisodeResponse::kError:
      absl::StrAppend(&line, "\"error\",\"code\":", answer.error().code(),
                      ",\"field\":", JsonString(answer.error().field()));
      break;
    case v1::EpisodeResponse::KIND_NOT_SET:
      absl::StrAppend(&line, "\"none\"");
      break;
  }
  absl::StrAppend(&line, ",\"attempt\":", attempt, "}\n");
  std::lock_guard<std::mutex> lock(mu_);
  if (file_ != nullptr) std::fputs(line.c_str(), file_);
}

absl::Status AnswersLog::Close() {
  std::lock_guard<std::mutex> lock(mu_);
  if (file_ == nullptr) return absl::OkStatus();
  const bool failed = std::ferror(file_) != 0;
  const bool closed = std::fclose(file_) == 0;
  file_ = nullptr;
  if (failed || !closed) {
    return absl::DataLossError(
        absl::StrCat("--answers-out: writing ", path_, " failed"));
  }
  return absl::OkStatus();
}

}  // namespace wentwrong::cli
