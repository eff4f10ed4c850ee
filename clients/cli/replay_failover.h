// What `wentwrong replay` adds for failover: the retry flags (a broken
// stream is resumed on the next --server target, clients/cpp/
// resilient_stream.h) and --answers-out, one JSON line per answer received.
#pragma once

#include <cstdint>
#include <cstdio>
#include <mutex>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "clients/cpp/resilient_stream.h"
#include "common/flags.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::cli {

struct RetryFlags {
  int64_t max_attempts = 5;      // --max-attempts
  double initial_backoff = 0.2;  // --initial-backoff, seconds
  double max_backoff = 5;        // --max-backoff, seconds
};

// Registers --max-attempts, --initial-backoff and --max-backoff.
void AddRetryFlags(FlagSet& flags, RetryFlags* f);

// The retry options of `servers` (--server: HOST:PORT, or several
// separated by commas), the flags and --connect-timeout (per attempt).
// InvalidArgument naming the flag: no target, an empty one, a bad value.
[[nodiscard]] absl::StatusOr<client::RetryOptions> ToRetryOptions(
    const std::string& servers, const RetryFlags& f, double connect_timeout);

// --answers-out: one JSON object per line per answer received, in the order
// each episode's answers came (episodes interleave under --parallel):
//   {"episode":"ep004","seq":12,"kind":"step","step":10,"attempt":1}
//   {"episode":"ep004","seq":130,"kind":"identification",
//    "trigger":"end","cause":"DIS","attempt":2}
// kind is session, step, identification or error (with "code" and
// "field"); attempt is the 1-based stream that delivered it. Thread-safe.
class AnswersLog {
 public:
  // Opens (truncates) `path`; InvalidArgument naming --answers-out when it
  // cannot.
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<AnswersLog>> Open(
      const std::string& path);
  ~AnswersLog();
  AnswersLog(const AnswersLog&) = delete;
  AnswersLog& operator=(const AnswersLog&) = delete;

  void Write(const std::string& episode_id, const v1::EpisodeResponse& answer,
             int attempt);
  // Flushes and closes; an error names the file.
  absl::Status Close();

 private:
  AnswersLog(std::FILE* file, std::string path)
      : file_(file), path_(std::move(path)) {}

  std::mutex mu_;
  std::FILE* file_ ABSL_GUARDED_BY(mu_);
  const std::string path_;
};

// JSON string literal of `s` (quotes included).
std::string JsonString(const std::string& s);

}  // namespace wentwrong::cli
