// Raw samples in batches (EpisodeRequest.raw_batch): a batched episode is
// answered exactly as its samples one by one, a bad sample in a batch is
// refused with its index while the others are taken, a batch over
// max_batch_samples is refused whole, the client's RawEpisodeRequests
// groups samples by window, /metrics counts batched samples, and the load
// generator streams raw forms batched or not.
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "clients/cpp/episode_requests.h"
#include "clients/cpp/load_generator.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "service/session.h"
#include "tests/service/raw_test_util.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

// Last: the <resolv.h> it includes defines _res, which Eigen uses.
#include <httplib.h>

namespace wentwrong::service {
namespace {

using ::google::protobuf::util::MessageDifferencer;
using ::testing::HasSubstr;
using wentwrong::testing::RawEpisode;
using wentwrong::testing::RawEpisodes;
using wentwrong::testing::RawRecorder;
using wentwrong::testing::RawStream;
using wentwrong::testing::TestModels;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::unique_ptr<Session> NewSession(SessionObserver* observer,
                                    const SessionOptions& options = {}) {
  v1::Start start;
  start.set_episode_id("batch");
  absl::StatusOr<std::unique_ptr<Session>> s =
      Session::Create(start, TestModels(), options, observer);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? *std::move(s) : nullptr;
}

// Every answer to requests[1..] (requests[0] is Start).
std::vector<v1::EpisodeResponse> RunAll(
    Session& session, const std::vector<v1::EpisodeRequest>& requests) {
  std::vector<v1::EpisodeResponse> out;
  for (size_t i = 1; i < requests.size(); ++i)
    session.Handle(requests[i], &out);
  return out;
}

std::vector<v1::EpisodeRequest> Batched(const RawEpisode& e,
                                        double window = 0.1) {
  client::EpisodeRequestOptions options;
  options.raw_batch_seconds = window;
  return client::RawEpisodeRequests(e.episode, e.raw, options);
}

v1::RawSample Gripper(double t, double force = 0) {
  v1::RawSample s;
  s.set_t(t);
  s.mutable_gripper()->set_finger_position(100);
  s.mutable_gripper()->set_force_n(force);
  s.mutable_gripper()->mutable_position()->set_z(0.3);
  return s;
}

v1::RawSample Laser(double t) {
  v1::RawSample s;
  s.set_t(t);
  s.mutable_laser()->set_distance_m(0.5);
  return s;
}

v1::RawSample Audio(double t, uint32_t rate = 16000) {
  v1::RawSample s;
  s.set_t(t);
  s.mutable_audio()->set_sample_rate_hz(rate);
  s.mutable_audio()->set_channels(1);
  s.mutable_audio()->set_pcm16(std::string(2048, '\0'));
  return s;
}

v1::EpisodeRequest Batch(uint64_t seq, const std::vector<v1::RawSample>& s) {
  v1::EpisodeRequest r;
  r.set_seq(seq);
  for (const v1::RawSample& sample : s) {
    *r.mutable_raw_batch()->add_samples() = sample;
  }
  return r;
}

TEST(RawBatchTest, ClientGroupsTheSamplesOfEachWindowInOrder) {
  const RawEpisode& e = RawEpisodes().at(0);
  const std::vector<v1::EpisodeRequest> batched = Batched(e);
  std::vector<v1::RawSample> samples;
  size_t batches = 0;
  for (size_t i = 0; i < batched.size(); ++i) {
    const v1::EpisodeRequest& r = batched[i];
    EXPECT_EQ(r.seq(), i + 1);
    EXPECT_FALSE(r.has_raw());
    if (!r.has_raw_batch()) continue;
    ++batches;
    ASSERT_GT(r.raw_batch().samples_size(), 0);
    const double window = std::floor(r.raw_batch().samples(0).t() / 0.1 + 1e-9);
    for (const v1::RawSample& s : r.raw_batch().samples()) {
      EXPECT_EQ(std::floor(s.t() / 0.1 + 1e-9), window) << "t " << s.t();
      samples.push_back(s);
    }
  }
  ASSERT_EQ(samples.size(), e.raw.size());
  for (size_t i = 0; i < samples.size(); ++i) {
    EXPECT_TRUE(MessageDifferencer::Equals(samples[i], e.raw[i])) << i;
  }
  // About one request per tick (plan events split a few windows).
  EXPECT_LE(batches, e.episode.steps.size() + 40);
  EXPECT_LT(batched.size() * 5, RawStream(e).size());
}

TEST(RawBatchTest, BatchedEpisodeIsAnsweredAsItsSamplesOneByOne) {
  for (const RawEpisode& e : RawEpisodes()) {
    SCOPED_TRACE(e.episode.info.id());
    RawRecorder single_counts, batch_counts;
    std::unique_ptr<Session> single = NewSession(&single_counts);
    std::unique_ptr<Session> batch = NewSession(&batch_counts);
    ASSERT_NE(single, nullptr);
    ASSERT_NE(batch, nullptr);
    const std::vector<v1::EpisodeRequest> batched = Batched(e);
    const std::vector<v1::EpisodeResponse> one = RunAll(*single, RawStream(e));
    const std::vector<v1::EpisodeResponse> many = RunAll(*batch, batched);
    ASSERT_EQ(one.size(), many.size());
    size_t steps = 0;
    for (size_t i = 0; i < one.size(); ++i) {
      ASSERT_EQ(one[i].kind_case(), many[i].kind_case()) << i;
      EXPECT_FALSE(many[i].has_error()) << many[i].error().message();
      const v1::EpisodeRequest& asked = batched.at(many[i].seq() - 1);
      if (many[i].has_step()) {
        ++steps;
        EXPECT_TRUE(asked.has_raw_batch() || asked.has_end());
        EXPECT_TRUE(MessageDifferencer::Equals(one[i].step(), many[i].step()))
            << "step " << one[i].step().step();
      } else if (many[i].has_identification()) {
        EXPECT_TRUE(MessageDifferencer::Equals(one[i].identification(),
                                               many[i].identification()));
      }
    }
    EXPECT_GT(steps, e.episode.steps.size() / 2);
    ASSERT_TRUE(many.back().has_identification());
    EXPECT_EQ(many.back().identification().trigger(),
              v1::Identification::TRIGGER_END);
    single.reset();
    batch.reset();
    for (int i = 0; i < fusion::kNumRawSensors; ++i) {
      EXPECT_GT(batch_counts.total.fusion.accepted[i], 0u) << i;
      EXPECT_EQ(batch_counts.total.fusion.accepted[i],
                single_counts.total.fusion.accepted[i])
          << i;
    }
    EXPECT_EQ(batch_counts.total.fusion.ticks,
              single_counts.total.fusion.ticks);
  }
}

TEST(RawBatchTest, BadSamplesAreRefusedWithTheirIndexAndTheRestTaken) {
  RawRecorder counts;
  std::unique_ptr<Session> session = NewSession(&counts);
  ASSERT_NE(session, nullptr);
  std::vector<v1::EpisodeResponse> out;
  session->Handle(Batch(2, {Audio(0.0), Gripper(0.0), Gripper(0.02, kNaN),
                            Laser(0.03), Audio(0.064, 8000), Gripper(0.04)}),
                  &out);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].seq(), 2u);
  EXPECT_EQ(out[0].error().code(),
            static_cast<int>(absl::StatusCode::kInvalidArgument));
  EXPECT_EQ(out[0].error().field(), "raw_batch.samples[2].gripper.force_n");
  EXPECT_THAT(out[0].error().message(), HasSubstr("raw_batch.samples[2]"));
  EXPECT_EQ(out[1].seq(), 2u);
  EXPECT_EQ(out[1].error().field(),
            "raw_batch.samples[4].audio.sample_rate_hz");
  EXPECT_EQ(counts.refused.size(), 2u);

  // The session goes on: the taken samples make ticks with the next ones.
  session->Handle(Batch(3, {Audio(0.064), Gripper(0.5), Laser(0.5)}), &out);
  v1::EpisodeRequest end;
  end.set_seq(4);
  end.mutable_end();
  session->Handle(end, &out);
  ASSERT_TRUE(out.back().has_identification());
  session.reset();
  EXPECT_EQ(counts.total.fusion
                .accepted[static_cast<int>(fusion::RawSensor::kGripper)],
            3u);
  EXPECT_EQ(
      counts.total.fusion.accepted[static_cast<int>(fusion::RawSensor::kLaser)],
      2u);
  EXPECT_EQ(
      counts.total.fusion.accepted[static_cast<int>(fusion::RawSensor::kAudio)],
      2u);
  EXPECT_EQ(counts.total.fusion
                .refused[static_cast<int>(fusion::RawSensor::kGripper)],
            1u);
  EXPECT_EQ(
      counts.total.fusion.refused[static_cast<int>(fusion::RawSensor::kAudio)],
      1u);
  EXPECT_GT(counts.total.fusion.ticks, 0u);
}

TEST(RawBatchTest, ABatchOverTheLimitIsRefusedWhole) {
  SessionOptions options;
  options.max_batch_samples = 3;
  RawRecorder counts;
  std::unique_ptr<Session> session = NewSession(&counts, options);
  ASSERT_NE(session, nullptr);
  std::vector<v1::EpisodeResponse> out;
  session->Handle(
      Batch(2, {Gripper(0.0), Gripper(0.02), Gripper(0.04), Gripper(0.06)}),
      &out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].seq(), 2u);
  EXPECT_EQ(out[0].error().code(),
            static_cast<int>(absl::StatusCode::kResourceExhausted));
  EXPECT_EQ(out[0].error().field(), "raw_batch.samples");
  EXPECT_THAT(out[0].error().message(), HasSubstr("--max-batch-samples"));
  EXPECT_EQ(
      counts.refused,
      std::vector<int>{static_cast<int>(absl::StatusCode::kResourceExhausted)});
  // Nothing of it was taken: a batch at the limit from the same time is.
  out.clear();
  session->Handle(Batch(3, {Gripper(0.0), Gripper(0.02), Gripper(0.04)}), &out);
  EXPECT_TRUE(out.empty());
  session.reset();
  EXPECT_EQ(counts.total.fusion
                .accepted[static_cast<int>(fusion::RawSensor::kGripper)],
            3u);

  options.max_batch_samples = 0;
  v1::Start start;
  start.set_episode_id("batch");
  EXPECT_EQ(Session::Create(start, TestModels(), options).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// The value of one series in /metrics text; -1 when absent.
double Series(const std::string& text, const std::string& series) {
  const size_t at = text.find("\n" + series + " ");
  if (at == std::string::npos) return -1;
  return std::stod(text.substr(at + series.size() + 2));
}

TEST(RawBatchServerTest, MetricsCountTheSamplesOfBatches) {
  ServerOptions options = wentwrong::testing::InProcessOptions();
  options.http_address = "127.0.0.1:0";
  Server server(options);
  absl::StatusOr<Server::Ports> ports = server.Start();
  ASSERT_TRUE(ports.ok()) << ports.status();
  std::unique_ptr<v1::AnomalyService::Stub> stub =
      v1::AnomalyService::NewStub(server.InProcessChannel());

  const RawEpisode& e = RawEpisodes().at(0);
  std::vector<v1::EpisodeRequest> requests = Batched(e);
  // A gripper reading with a NaN force at the end of the last batch.
  v1::EpisodeRequest* last = nullptr;
  for (v1::EpisodeRequest& r : requests) {
    if (r.has_raw_batch()) last = &r;
  }
  ASSERT_NE(last, nullptr);
  const v1::RawBatch& batch = last->raw_batch();
  const v1::RawSample bad =
      Gripper(batch.samples(batch.samples_size() - 1).t(), kNaN);
  *last->mutable_raw_batch()->add_samples() = bad;
  const wentwrong::testing::StreamResult result =
      wentwrong::testing::RunStream(*stub, requests);
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  const std::vector<v1::EpisodeResponse> errors =
      wentwrong::testing::OfKind(result.responses, v1::EpisodeResponse::kError);
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_THAT(errors[0].error().field(), HasSubstr("raw_batch.samples["));
  for (int i = 0; i < 500 && server.open_streams() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }

  httplib::Client http("127.0.0.1", ports->http);
  httplib::Result res = http.Get("/metrics");
  ASSERT_TRUE(res);
  const std::string& text = res->body;
  uint64_t samples[4] = {};
  for (const v1::RawSample& s : e.raw) {
    ++samples[static_cast<int>(s.kind_case()) - 2];
  }
  const char* sensors[4] = {"audio", "gripper", "laser", "objects"};
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(Series(text, absl::StrFormat("wentwrong_raw_samples_total{"
                                           "outcome=\"accepted\",sensor="
                                           "\"%s\"}",
                                           sensors[i])),
              static_cast<double>(samples[i]))
        << sensors[i];
  }
  EXPECT_EQ(Series(text,
                   "wentwrong_raw_samples_total{outcome=\"refused\",sensor="
                   "\"gripper\"}"),
            1);
  EXPECT_EQ(
      Series(text,
             "wentwrong_requests_refused_total{code=\"INVALID_ARGUMENT\"}"),
      1);
  server.Shutdown();
}

TEST(RawBatchServerTest, LoadGeneratorStreamsRawFormsBatchedOrNot) {
  ServerOptions options = wentwrong::testing::InProcessOptions();
  options.grpc_address = "127.0.0.1:0";
  Server server(options);
  absl::StatusOr<Server::Ports> ports = server.Start();
  ASSERT_TRUE(ports.ok()) << ports.status();
  const std::string target = absl::StrCat("127.0.0.1:", ports->grpc);
  std::vector<Episode> episodes;
  std::vector<std::vector<v1::RawSample>> raw;
  for (const RawEpisode& e : RawEpisodes()) {
    episodes.push_back(e.episode);
    raw.push_back(e.raw);
  }
  for (const double window : {0.1, 0.0}) {
    SCOPED_TRACE(window);
    client::LoadOptions load;
    load.robots = 2;
    load.duration_seconds = 1;
    load.channels = 1;
    load.raw_batch_seconds = window;
    absl::StatusOr<client::LoadReport> r =
        client::RunRawLoad(target, episodes, raw, load);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->episodes_started, 2u);
    EXPECT_EQ(r->request_errors, 0u);
    EXPECT_EQ(r->stream_errors, 0u)
        << ::testing::PrintToString(r->error_examples);
    EXPECT_EQ(r->observations_sent, 0u);
    EXPECT_GT(r->requests_sent, 0u);
    EXPECT_GT(r->observations_answered, 0u);  // ticks fused and stepped
    EXPECT_GT(r->latency_p50_seconds, 0);
    if (window > 0) {
      EXPECT_GT(r->raw_samples_sent, 2 * r->requests_sent);
    } else {
      EXPECT_LE(r->raw_samples_sent, r->requests_sent);  // and plan events
      EXPECT_GT(r->raw_samples_sent, 0u);
    }
  }
  raw.pop_back();
  EXPECT_EQ(client::RunRawLoad(target, episodes, raw, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  server.Shutdown();
}

}  // namespace
}  // namespace wentwrong::service
