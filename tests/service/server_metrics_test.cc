// What /metrics serves after some streams, and that promtool accepts it.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_format.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/service/raw_test_util.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

// Last: the <resolv.h> it includes defines _res, which Eigen uses.
#include <httplib.h>

namespace wentwrong::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

class ServerMetricsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    service::ServerOptions options = InProcessOptions();
    options.http_address = "127.0.0.1:0";
    server_ = std::make_unique<service::Server>(options);
    absl::StatusOr<service::Server::Ports> ports = server_->Start();
    ASSERT_TRUE(ports.ok()) << ports.status();
    client_ = std::make_unique<httplib::Client>("127.0.0.1", ports->http);
    stub_ = v1::AnomalyService::NewStub(server_->InProcessChannel());
  }

  std::string Scrape() {
    httplib::Result res = client_->Get("/metrics");
    EXPECT_TRUE(res);
    if (!res) return "";
    EXPECT_EQ(res->status, 200);
    EXPECT_EQ(res->get_header_value("Content-Type"),
              "text/plain; version=0.0.4");
    return res->body;
  }

  // Streams one good episode and one refused Start.
  size_t StreamSome() {
    const Episode& episode = SampleEpisodes().episodes.at(0);
    EXPECT_TRUE(RunStream(*stub_, EpisodeStream(episode)).status.ok());
    std::vector<v1::EpisodeRequest> bad = EpisodeStream(episode);
    bad.front().mutable_start()->set_model_set("no-such-set");
    EXPECT_EQ(RunStream(*stub_, bad).status.error_code(),
              grpc::StatusCode::NOT_FOUND);
    // The episode counters move in OnDone, just after the client's Finish.
    for (int i = 0; i < 500 && server_->open_streams() > 0; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return episode.steps.size();
  }

  std::unique_ptr<service::Server> server_;
  std::unique_ptr<httplib::Client> client_;
  std::unique_ptr<v1::AnomalyService::Stub> stub_;
};

TEST_F(ServerMetricsTest, CountsWhatTheStreamsDid) {
  const size_t steps = StreamSome();
  const std::string text = Scrape();
  EXPECT_THAT(text, HasSubstr(absl::StrFormat(
                        "wentwrong_observations_total %d\n", steps)));
  EXPECT_THAT(text,
              HasSubstr("wentwrong_episodes_total{outcome=\"identified\"} 1"));
  EXPECT_THAT(text, HasSubstr("wentwrong_episodes_total{outcome=\"error\"} 1"));
  EXPECT_THAT(text, HasSubstr("wentwrong_active_sessions 0"));
  EXPECT_THAT(text,
              HasSubstr("wentwrong_stream_errors_total{code=\"NOT_FOUND\"} 1"));
  EXPECT_THAT(text,
              HasSubstr("wentwrong_model_reloads_total{result=\"ok\"} 1"));
  for (const v1::EngineSummary& engine : TestModels()->summary.engines()) {
    EXPECT_THAT(text, HasSubstr(absl::StrFormat(
                          "wentwrong_model_info{engine=\"%s\",model_set="
                          "\"default\",version=\"%s\"} 1",
                          engine.engine(), TestModels()->summary.version())));
    EXPECT_THAT(text,
                HasSubstr(absl::StrFormat(
                    "wentwrong_step_latency_seconds_count{engine=\"%s\"} %d",
                    engine.engine(), steps)));
    EXPECT_THAT(text, HasSubstr(absl::StrFormat(
                          "wentwrong_identification_latency_seconds_count{"
                          "engine=\"%s\"} ",
                          engine.engine())));
  }
  EXPECT_THAT(text, HasSubstr("wentwrong_identifications_total{cause="));
  EXPECT_THAT(text, HasSubstr("trigger=\"end\""));
  // Bounded labels: no episode ids.
  EXPECT_THAT(text, Not(HasSubstr(SampleEpisodes().episodes.at(0).info.id())));
}

TEST_F(ServerMetricsTest, RefusedRequestsAreCountedByCode) {
  std::vector<v1::EpisodeRequest> requests =
      EpisodeStream(SampleEpisodes().episodes.at(0));
  requests.resize(3);
  requests.push_back(requests[1]);  // time repeated
  requests.back().set_seq(4);
  ASSERT_TRUE(RunStream(*stub_, requests).status.ok());
  EXPECT_THAT(
      Scrape(),
      HasSubstr(
          "wentwrong_requests_refused_total{code=\"INVALID_ARGUMENT\"} 1"));
}

// The value of the series `name{labels}` in `text`; -1 when it is absent.
double Series(const std::string& text, const std::string& series) {
  const size_t at = text.find("\n" + series + " ");
  if (at == std::string::npos) return -1;
  return std::stod(text.substr(at + series.size() + 2));
}

TEST_F(ServerMetricsTest, RawSamplesAreCountedBySensorAndOutcome) {
  const std::string before = Scrape();
  for (const char* sensor : {"audio", "gripper", "laser", "objects"}) {
    for (const char* outcome : {"accepted", "refused", "late"}) {
      EXPECT_EQ(Series(before, absl::StrFormat("wentwrong_raw_samples_total{"
                                               "outcome=\"%s\",sensor=\"%s\"}",
                                               outcome, sensor)),
                0)
          << sensor << " " << outcome;
    }
  }
  const RawEpisode& e = RawEpisodes().at(0);
  std::vector<v1::EpisodeRequest> requests = RawStream(e);
  // A gripper reading with a NaN force before End: refused, counted.
  v1::EpisodeRequest bad = requests.at(requests.size() - 2);
  ASSERT_TRUE(bad.has_raw());
  bad.mutable_raw()->mutable_gripper()->set_force_n(std::nan(""));
  requests.insert(requests.end() - 1, bad);
  for (size_t i = 0; i < requests.size(); ++i) requests[i].set_seq(i + 1);
  const StreamResult result = RunStream(*stub_, requests);
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  ASSERT_EQ(OfKind(result.responses, v1::EpisodeResponse::kError).size(), 1u);
  for (int i = 0; i < 500 && server_->open_streams() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const std::string text = Scrape();
  uint64_t samples[4] = {};
  for (const v1::EpisodeRequest& r : requests) {
    if (r.has_raw()) ++samples[static_cast<int>(r.raw().kind_case()) - 2];
  }
  const char* sensors[4] = {"audio", "gripper", "laser", "objects"};
  for (int i = 0; i < 4; ++i) {
    const double accepted = Series(
        text, absl::StrFormat(
                  "wentwrong_raw_samples_total{outcome=\"accepted\",sensor="
                  "\"%s\"}",
                  sensors[i]));
    EXPECT_EQ(accepted, static_cast<double>(samples[i] - (i == 1 ? 1 : 0)))
        << sensors[i];
  }
  EXPECT_EQ(Series(text,
                   "wentwrong_raw_samples_total{outcome=\"refused\",sensor="
                   "\"gripper\"}"),
            1);
  EXPECT_EQ(Series(text,
                   "wentwrong_requests_refused_total{code="
                   "\"INVALID_ARGUMENT\"}"),
            1);
  const size_t steps =
      OfKind(result.responses, v1::EpisodeResponse::kStep).size();
  EXPECT_EQ(Series(text, "wentwrong_raw_ticks_total{outcome=\"fused\"}"),
            static_cast<double>(steps));
  EXPECT_EQ(Series(text, "wentwrong_observations_total"),
            static_cast<double>(steps));
  EXPECT_GE(Series(text, "wentwrong_raw_missing_ticks_total{sensor=\"audio\"}"),
            0);
}

TEST_F(ServerMetricsTest, PromtoolAcceptsTheText) {
  const char* promtool = "/usr/bin/promtool";
  if (!std::filesystem::exists(promtool)) {
    GTEST_SKIP() << "no " << promtool << " (Debian package prometheus)";
  }
  StreamSome();
  ASSERT_TRUE(RunStream(*stub_, RawStream(RawEpisodes().at(0))).status.ok());
  const std::filesystem::path file =
      std::filesystem::temp_directory_path() /
      absl::StrFormat("wentwrong-metrics-%d.txt", getpid());
  {
    std::ofstream out(file);
    out << Scrape();
  }
  const std::string command =
      absl::StrFormat("%s check metrics < '%s' 2>&1", promtool, file.string());
  FILE* pipe = popen(command.c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  std::string output;
  char buffer[512];
  while (fgets(buffer, sizeof buffer, pipe) != nullptr) output += buffer;
  const int status = pclose(pipe);
  std::filesystem::remove(file);
  EXPECT_EQ(status, 0) << output;
  EXPECT_EQ(output, "") << output;
}

}  // namespace
}  // namespace wentwrong::testing
