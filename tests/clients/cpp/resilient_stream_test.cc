// ResilientStream and StreamEpisodeResilient against real servers on
// loopback TCP ports: a replica shut down mid-episode, every target dead, a
// draining replica's retry hint, a model version changed under a resume,
// requests kept past their bound.
#include "clients/cpp/resilient_stream.h"

#include <unistd.h>

#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "clients/cpp/episode_requests.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "service/service_core.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

namespace wentwrong::client {
namespace {

using ::google::protobuf::util::MessageDifferencer;
using ::testing::HasSubstr;

// A server on a free loopback port, and its HOST:PORT.
struct Replica {
  std::unique_ptr<service::Server> server;
  std::string target;
};

Replica StartReplica() {
  service::ServerOptions options = wentwrong::testing::InProcessOptions();
  options.grpc_address = "127.0.0.1:0";
  Replica replica;
  replica.server = std::make_unique<service::Server>(options);
  absl::StatusOr<service::Server::Ports> ports = replica.server->Start();
  EXPECT_TRUE(ports.ok()) << ports.status();
  if (!ports.ok()) return Replica{};
  replica.target = "127.0.0.1:" + std::to_string(ports->grpc);
  return replica;
}

// A loopback address nothing listens on: a server's port after it stopped.
std::string DeadTarget() {
  Replica replica = StartReplica();
  replica.server->Shutdown();
  return replica.target;
}

const Episode& SampleEpisode(size_t i) {
  return wentwrong::testing::SampleEpisodes().episodes.at(i);
}

// Fast retries, so that the tests spend their time streaming.
RetryOptions FastRetries(std::vector<std::string> targets) {
  RetryOptions options;
  options.targets = std::move(targets);
  options.initial_backoff_s = 0.01;
  options.max_backoff_s = 0.05;
  options.seed = 1;
  return options;
}

void ExpectSameAnswers(const EpisodeAnswers& got, const EpisodeAnswers& want) {
  EXPECT_TRUE(MessageDifferencer::Equals(got.session, want.session));
  ASSERT_EQ(got.steps.size(), want.steps.size());
  for (size_t i = 0; i < got.steps.size(); ++i) {
    EXPECT_TRUE(MessageDifferencer::Equals(got.steps[i], want.steps[i]))
        << "step " << i;
  }
  ASSERT_EQ(got.identifications.size(), want.identifications.size());
  for (size_t i = 0; i < got.identifications.size(); ++i) {
    EXPECT_TRUE(MessageDifferencer::Equals(got.identifications[i],
                                           want.identifications[i]))
        << got.identifications[i].DebugString() << "\nvs\n"
        << want.identifications[i].DebugString();
  }
  ASSERT_EQ(got.errors.size(), want.errors.size());
  for (size_t i = 0; i < got.errors.size(); ++i) {
    EXPECT_TRUE(MessageDifferencer::Equals(got.errors[i], want.errors[i]));
  }
}

class ResilientStreamTest : public ::testing::Test {
 protected:
  void SetUp() override {
    first_ = StartReplica();
    second_ = StartReplica();
    ASSERT_NE(first_.server, nullptr);
    ASSERT_NE(second_.server, nullptr);
  }

  // The answers of an uninterrupted run on the second replica.
  EpisodeAnswers Uninterrupted(
      const std::vector<v1::EpisodeRequest>& requests) {
    absl::StatusOr<ResilientAnswers> whole = StreamEpisodeResilient(
        requests, StreamOptions{}, FastRetries({second_.target}));
    EXPECT_TRUE(whole.ok()) << whole.status();
    if (!whole.ok()) return {};
    EXPECT_TRUE(whole->answers.status.ok())
        << whole->answers.status.error_message();
    EXPECT_EQ(whole->attempts.size(), 1u);
    return whole->answers;
  }

  // Streams `requests` paced (so that the first replica is still streaming
  // when it goes) to the first replica, then the second; the first is shut
  // down from another thread once `cut_after` answers came, before the
  // next answer is taken.
  absl::StatusOr<ResilientAnswers> StreamWithFailover(
      const std::vector<v1::EpisodeRequest>& requests, uint64_t cut_after,
      RetryOptions retry, std::vector<int>* answer_attempts) {
    StreamOptions paced;
    paced.realtime = true;
    paced.speed = 5;  // a 20 s episode in 4 s; the shutdown's grace is 1 s
    uint64_t seen = 0;
    return StreamEpisodeResilient(
        requests, paced, retry,
        [&](const v1::EpisodeResponse& answer, int attempt) {
          answer_attempts->push_back(attempt);
          if (!answer.has_session() && ++seen == cut_after) {
            std::thread([this] { first_.server->Shutdown(); }).join();
          }
        });
  }

  Replica first_;
  Replica second_;
};

TEST_F(ResilientStreamTest, AReplicaGoneMidEpisodeIsResumedOnTheNext) {
  const std::vector<v1::EpisodeRequest> requests =
      EpisodeRequests(SampleEpisode(1));
  const EpisodeAnswers whole = Uninterrupted(requests);
  ASSERT_GT(whole.steps.size(), 40u);
  std::vector<int> attempts_of_answers;
  absl::StatusOr<ResilientAnswers> resumed = StreamWithFailover(
      requests, 20, FastRetries({first_.target, second_.target}),
      &attempts_of_answers);
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_TRUE(resumed->answers.status.ok())
      << resumed->answers.status.error_message();
  ASSERT_EQ(resumed->attempts.size(), 2u);
  EXPECT_EQ(resumed->attempts[0].target, first_.target);
  EXPECT_TRUE(IsRetryable(resumed->attempts[0].status))
      << resumed->attempts[0].status.error_code() << " "
      << resumed->attempts[0].status.error_message();
  EXPECT_GE(resumed->attempts[0].answers, 20u);
  EXPECT_EQ(resumed->attempts[1].target, second_.target);
  EXPECT_TRUE(resumed->attempts[1].status.ok());
  EXPECT_EQ(resumed->attempts[0].answers + resumed->attempts[1].answers,
            whole.steps.size() + whole.identifications.size());
  // Every answer once, in order, the same as the uninterrupted run's.
  ExpectSameAnswers(resumed->answers, whole);
  for (size_t i = 0; i < resumed->answers.steps.size(); ++i) {
    EXPECT_EQ(resumed->answers.steps[i].step(), i);
  }
  EXPECT_EQ(attempts_of_answers.front(), 1);
  EXPECT_EQ(attempts_of_answers.back(), 2);
  // The second replica was told to resume.
  EXPECT_THAT(second_.server->metrics().Serialize(),
              HasSubstr("\nwentwrong_streams_resumed_total 1\n"));
}

TEST_F(ResilientStreamTest, EveryTargetDeadFailsAfterMaxAttempts) {
  RetryOptions retry = FastRetries({DeadTarget(), DeadTarget()});
  retry.max_attempts = 3;
  absl::StatusOr<ResilientAnswers> answers = StreamEpisodeResilient(
      EpisodeRequests(SampleEpisode(0)), StreamOptions{}, retry);
  ASSERT_TRUE(answers.ok()) << answers.status();
  EXPECT_EQ(answers->answers.status.error_code(),
            grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(answers->answers.status.error_message(),
              HasSubstr("gave up after 3 attempts"));
  ASSERT_EQ(answers->attempts.size(), 3u);
  EXPECT_EQ(answers->attempts[0].target, retry.targets[0]);
  EXPECT_EQ(answers->attempts[1].target, retry.targets[1]);
  EXPECT_EQ(answers->attempts[2].target, retry.targets[0]);
  for (const StreamAttempt& attempt : answers->attempts) {
    EXPECT_EQ(attempt.status.error_code(), grpc::StatusCode::UNAVAILABLE);
    EXPECT_THAT(attempt.status.error_message(), HasSubstr("cannot connect"));
  }
  EXPECT_FALSE(answers->answers.has_session);
  // The waits grow with the backoff, within the jitter.
  EXPECT_EQ(answers->attempts[0].wait_s, 0);
  EXPECT_GE(answers->attempts[1].wait_s, 0.01 * 0.8);
  EXPECT_LE(answers->attempts[1].wait_s, 0.01 * 1.2);
  EXPECT_GE(answers->attempts[2].wait_s, 0.02 * 0.8);
  EXPECT_LE(answers->attempts[2].wait_s, 0.02 * 1.2);
}

TEST_F(ResilientStreamTest, ADrainingReplicasRetryHintIsTheLeastWait) {
  first_.server->core().StartDraining();
  const std::vector<v1::EpisodeRequest> requests =
      EpisodeRequests(SampleEpisode(2));
  const EpisodeAnswers whole = Uninterrupted(requests);
  absl::StatusOr<ResilientAnswers> answers = StreamEpisodeResilient(
      requests, StreamOptions{}, FastRetries({first_.target, second_.target}));
  ASSERT_TRUE(answers.ok()) << answers.status();
  EXPECT_TRUE(answers->answers.status.ok());
  ASSERT_EQ(answers->attempts.size(), 2u);
  EXPECT_EQ(answers->attempts[0].status.error_code(),
            grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(answers->attempts[0].status.error_message(),
              HasSubstr("draining"));
  // The backoff alone would be about 0.01 s.
  EXPECT_GE(answers->attempts[1].wait_s,
            service::ServiceCore::kDrainRetryPushbackMs / 1000.0);
  EXPECT_EQ(std::string(kRetryPushbackKey),
            service::ServiceCore::kRetryPushbackKey);
  ExpectSameAnswers(answers->answers, whole);
}

TEST_F(ResilientStreamTest, AStatusTheServerChoseIsNotRetried) {
  std::vector<v1::EpisodeRequest> requests = EpisodeRequests(SampleEpisode(0));
  requests[0].mutable_start()->add_engines("no-such-engine");
  absl::StatusOr<ResilientAnswers> answers = StreamEpisodeResilient(
      requests, StreamOptions{}, FastRetries({first_.target, second_.target}));
  ASSERT_TRUE(answers.ok()) << answers.status();
  EXPECT_EQ(answers->answers.status.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(answers->attempts.size(), 1u);
}

TEST_F(ResilientStreamTest, AnotherModelVersionOnTheNextReplicaFails) {
  const std::vector<v1::EpisodeRequest> requests =
      EpisodeRequests(SampleEpisode(1));
  // The second replica serves another version of the same models.
  const std::filesystem::path other =
      std::filesystem::temp_directory_path() /
      ("wentwrong-resilient-models-" + std::to_string(getpid()));
  std::filesystem::remove_all(other);
  std::filesystem::copy(wentwrong::testing::TestModelRoot(), other,
                        std::filesystem::copy_options::recursive);
  const std::filesystem::path set = other / "default";
  const std::filesystem::path version =
      std::filesystem::directory_iterator(set)->path();
  const std::string old_name = version.filename().string();
  const std::filesystem::path renamed = set / "29991231T000000.000Z";
  std::filesystem::rename(version, renamed);
  {
    std::ifstream in(renamed / "MANIFEST");
    std::stringstream text;
    text << in.rdbuf();
    std::string manifest = text.str();
    manifest.replace(manifest.find(old_name), old_name.size(),
                     "29991231T000000.000Z");
    std::ofstream(renamed / "MANIFEST") << manifest;
  }
  service::ServerOptions options = wentwrong::testing::InProcessOptions();
  options.grpc_address = "127.0.0.1:0";
  options.models = other.string();
  auto server = std::make_unique<service::Server>(options);
  absl::StatusOr<service::Server::Ports> ports = server->Start();
  ASSERT_TRUE(ports.ok()) << ports.status();
  second_.server = std::move(server);
  second_.target = "127.0.0.1:" + std::to_string(ports->grpc);

  std::vector<int> attempts_of_answers;
  absl::StatusOr<ResilientAnswers> answers = StreamWithFailover(
      requests, 10, FastRetries({first_.target, second_.target}),
      &attempts_of_answers);
  std::filesystem::remove_all(other);
  ASSERT_TRUE(answers.ok()) << answers.status();
  EXPECT_EQ(answers->answers.status.error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(answers->answers.status.error_message(),
              HasSubstr("29991231T000000.000Z"));
  EXPECT_EQ(answers->attempts.size(), 2u);
  EXPECT_EQ(answers->answers.final_identification(), nullptr);
}

TEST_F(ResilientStreamTest, RequestsPastTheKeptBoundCannotBeResumed) {
  RetryOptions retry = FastRetries({first_.target, second_.target});
  retry.max_kept_requests = 5;
  std::vector<int> attempts_of_answers;
  absl::StatusOr<ResilientAnswers> answers = StreamWithFailover(
      EpisodeRequests(SampleEpisode(1)), 20, retry, &attempts_of_answers);
  ASSERT_TRUE(answers.ok()) << answers.status();
  EXPECT_FALSE(answers->answers.status.ok());
  EXPECT_THAT(answers->answers.status.error_message(),
              HasSubstr("cannot resume"));
  EXPECT_THAT(answers->answers.status.error_message(),
              HasSubstr("max_kept_requests"));
  EXPECT_EQ(answers->attempts.size(), 1u);
}

TEST_F(ResilientStreamTest, LiveStreamDeliversEveryAnswerOnceAcrossABreak) {
  const std::vector<v1::EpisodeRequest> requests =
      EpisodeRequests(SampleEpisode(3));
  const EpisodeAnswers whole = Uninterrupted(requests);
  std::mutex mu;
  std::condition_variable answered;
  std::vector<v1::EpisodeResponse> got;
  std::vector<int> attempts;
  absl::StatusOr<std::unique_ptr<ResilientStream>> stream =
      ResilientStream::Open(
          FastRetries({first_.target, second_.target}),
          [&](const v1::EpisodeResponse& answer, int attempt) {
            std::lock_guard<std::mutex> lock(mu);
            got.push_back(answer);
            attempts.push_back(attempt);
            answered.notify_all();
          });
  ASSERT_TRUE(stream.ok()) << stream.status();
  // The robot: the first half; once 10 steps are answered the replica goes
  // (the stream, waiting for more, is cut); then the rest.
  const size_t half = requests.size() / 2;
  for (size_t i = 0; i < half; ++i) {
    ASSERT_TRUE((*stream)->Send(requests[i]).ok());
  }
  {
    std::unique_lock<std::mutex> lock(mu);
    answered.wait(lock, [&] { return got.size() > 10; });
  }
  first_.server->Shutdown();
  for (size_t i = half; i < requests.size(); ++i) {
    ASSERT_TRUE((*stream)->Send(requests[i]).ok());
  }
  const ResilientStream::Result result = (*stream)->Finish();
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  EXPECT_EQ(result.requests_sent, requests.size());
  ASSERT_FALSE(got.empty());
  EXPECT_TRUE(got.front().has_session());
  std::vector<uint32_t> steps;
  for (const v1::EpisodeResponse& answer : got) {
    if (answer.has_step()) steps.push_back(answer.step().step());
  }
  ASSERT_EQ(steps.size(), whole.steps.size());
  for (size_t i = 0; i < steps.size(); ++i) EXPECT_EQ(steps[i], i);
  EXPECT_TRUE(got.back().has_identification());
  ASSERT_NE(whole.final_identification(), nullptr);
  EXPECT_TRUE(MessageDifferencer::Equals(got.back().identification(),
                                         *whole.final_identification()));
  EXPECT_EQ(result.answers, got.size() - 1);
  ASSERT_EQ(result.attempts.size(), 2u);
  EXPECT_GT(result.attempts[0].answers, 0u);
  EXPECT_EQ(attempts.front(), 1);
  EXPECT_EQ(attempts.back(), 2);
}

TEST_F(ResilientStreamTest, BadOptionsAndRequestsAreRefused) {
  RetryOptions none;
  EXPECT_THAT(ResilientStream::Open(none, nullptr).status().message(),
              HasSubstr("targets"));
  RetryOptions zero = FastRetries({first_.target});
  zero.max_attempts = 0;
  EXPECT_THAT(ResilientStream::Open(zero, nullptr).status().message(),
              HasSubstr("max_attempts"));
  RetryOptions jitter = FastRetries({first_.target});
  jitter.jitter = 1.5;
  EXPECT_THAT(ResilientStream::Open(jitter, nullptr).status().message(),
              HasSubstr("jitter"));
  absl::StatusOr<std::unique_ptr<ResilientStream>> stream =
      ResilientStream::Open(FastRetries({first_.target}), nullptr);
  ASSERT_TRUE(stream.ok());
  std::vector<v1::EpisodeRequest> requests = EpisodeRequests(SampleEpisode(0));
  EXPECT_EQ((*stream)->Send(requests[1]).code(),
            absl::StatusCode::kInvalidArgument);
  (*stream)->Cancel();
  EXPECT_EQ((*stream)->Finish().status.error_code(),
            grpc::StatusCode::CANCELLED);
  EXPECT_EQ((*stream)->Send(requests[0]).code(), absl::StatusCode::kCancelled);
}

TEST(IsRetryableTest, TransportBreaksYesTheServersOwnStatusesNo) {
  using grpc::Status;
  using grpc::StatusCode;
  EXPECT_TRUE(IsRetryable(Status(StatusCode::UNAVAILABLE, "Socket closed")));
  EXPECT_TRUE(IsRetryable(
      Status(StatusCode::INTERNAL, "Received RST_STREAM with error code 2")));
  EXPECT_TRUE(IsRetryable(Status(StatusCode::UNKNOWN, "Stream removed")));
  EXPECT_FALSE(IsRetryable(Status(StatusCode::INTERNAL, "engine failed")));
  EXPECT_FALSE(IsRetryable(
      Status(StatusCode::DEADLINE_EXCEEDED, "idle for 60 s (--idle-timeout)")));
  EXPECT_TRUE(IsRetryable(Status(StatusCode::DEADLINE_EXCEEDED, "proxy")));
  EXPECT_FALSE(IsRetryable(Status(StatusCode::NOT_FOUND, "no such set")));
  EXPECT_FALSE(IsRetryable(Status(StatusCode::FAILED_PRECONDITION, "v")));
  EXPECT_FALSE(IsRetryable(Status(StatusCode::RESOURCE_EXHAUSTED, "full")));
}

}  // namespace
}  // namespace wentwrong::client
