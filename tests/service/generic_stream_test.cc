// A generic (CSV-imported) model set served by the server: its streams
// take GenericObservations; one without a value the model needs is refused
// in the stream while the session goes on (values it does not know are
// ignored, as the encoder documents).
#include <unistd.h>

#include <filesystem>
#include <memory>
#include <numeric>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "engine/data/csv_import.h"
#include "engine/identify/registry.h"
#include "engine/model/model_set.h"
#include "engine/train/train.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/service/server_test_util.h"

namespace wentwrong::testing {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using v1::EpisodeRequest;
using v1::EpisodeResponse;

// Four episodes of two numeric columns: two SAFE, two where `a` jumps.
std::string Csv() {
  std::string csv = "episode,t,a,b,label\n";
  for (int e = 0; e < 4; ++e) {
    const bool spike = e >= 2;
    for (int i = 0; i < 20; ++i) {
      const double a = spike && i >= 10 ? 5.0 + 0.1 * i : 0.01 * (i % 3);
      csv += absl::StrFormat("ep%d,%.1f,%g,%g,%s\n", e, 0.1 * i, a,
                             0.5 + 0.01 * i, spike ? "SPIKE" : "SAFE");
    }
  }
  return csv;
}

class GenericStreamTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            absl::StrFormat("wentwrong_generic_models_%d", getpid());
    fs::remove_all(root_);
    std::istringstream in(Csv());
    CsvImportOptions csv;
    csv.episode_column = "episode";
    csv.time_column = "t";
    csv.episode_label_column = "label";
    absl::StatusOr<Dataset> data = ImportCsv(in, csv);
    ASSERT_TRUE(data.ok()) << data.status();
    data_ = *std::move(data);
    std::vector<int> all(data_.episodes.size());
    std::iota(all.begin(), all.end(), 0);
    absl::StatusOr<model::VersionWriter> writer =
        model::VersionWriter::Begin(root_, "generic");
    ASSERT_TRUE(writer.ok()) << writer.status();
    for (const char* engine : {"crf-arow", "forest", "hmm"}) {
      TrainOptions options;
      options.seed = 1;
      if (std::string(engine) == "crf-arow") options.params = {{"epochs", "5"}};
      absl::StatusOr<TrainResult> trained =
          train::TrainEngine(data_, all, engine, options);
      ASSERT_TRUE(trained.ok()) << trained.status();
      ASSERT_TRUE(writer->Add(trained->bundle).ok());
      bundles_.push_back(trained->bundle);
    }
    ASSERT_TRUE(writer->Commit().ok());

    service::ServerOptions server = InProcessOptions();
    server.models = root_;
    server.model_set = "generic";
    server_ = StartServer(server);
    ASSERT_NE(server_, nullptr);
    stub_ = v1::AnomalyService::NewStub(server_->InProcessChannel());
  }
  void TearDown() override {
    server_.reset();
    fs::remove_all(root_);
  }

  fs::path root_;
  Dataset data_;
  std::vector<v1::ModelBundle> bundles_;  // crf-arow, forest, hmm
  std::unique_ptr<service::Server> server_;
  std::unique_ptr<v1::AnomalyService::Stub> stub_;
};

TEST_F(GenericStreamTest, MissingValueIsRefusedAndTheSessionGoesOn) {
  std::vector<EpisodeRequest> requests = EpisodeStream(data_.episodes.at(2));
  ASSERT_GT(requests.size(), 6u);
  // seq 3 lacks "b"; seq 5 has a value the schema does not know.
  requests[2]
      .mutable_observation()
      ->mutable_generic()
      ->mutable_numeric()
      ->erase("b");
  (*requests[4]
        .mutable_observation()
        ->mutable_generic()
        ->mutable_numeric())["c"] = 1.0;
  StreamResult result = RunStream(*stub_, requests);
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  EXPECT_EQ(result.responses.front().session().model_set(), "generic");
  std::vector<EpisodeResponse> errors =
      OfKind(result.responses, EpisodeResponse::kError);
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0].seq(), 3u);
  EXPECT_EQ(errors[0].error().code(),
            static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT));
  EXPECT_THAT(errors[0].error().field(), HasSubstr("observation.generic"));
  EXPECT_THAT(errors[0].error().message(), HasSubstr("no value \"b\""));
  const EpisodeResponse& last = result.responses.back();
  ASSERT_EQ(last.kind_case(), EpisodeResponse::kIdentification);
  EXPECT_EQ(last.identification().steps(),
            data_.episodes.at(2).steps.size() - 1);
}

// The served encoding (generic/v2, window statistics over a session's
// ring buffers) and the engines' online steps give, bit for bit, the
// probabilities of offline encoding: the forest's vote shares and the HMM's
// filtered posteriors (a continuous function of every feature).
TEST_F(GenericStreamTest, StreamedProbabilitiesEqualOfflineBitForBit) {
  ASSERT_EQ(bundles_[1].schema().encoder(), "generic/v2");
  for (int e : {0, 3}) {
    const Episode& episode = data_.episodes.at(e);
    StreamResult result = RunStream(*stub_, EpisodeStream(episode));
    ASSERT_TRUE(result.status.ok()) << result.status.error_message();
    const std::vector<EpisodeResponse> steps =
        OfKind(result.responses, EpisodeResponse::kStep);
    ASSERT_EQ(steps.size(), episode.steps.size());
    for (const v1::ModelBundle& bundle : bundles_) {
      if (bundle.engine() == "crf-arow") continue;
      absl::StatusOr<std::unique_ptr<Engine>> engine = LoadEngine(bundle);
      ASSERT_TRUE(engine.ok()) << engine.status();
      absl::StatusOr<std::vector<LabelledSequence>> x =
          train::EncodeEpisodes(bundle, data_, {e});
      ASSERT_TRUE(x.ok()) << x.status();
      std::unique_ptr<EngineState> state = (*engine)->NewState();
      std::vector<float> probs((*engine)->num_classes());
      for (size_t t = 0; t < steps.size(); ++t) {
        state->Step((*x)[0].x.row(static_cast<Eigen::Index>(t)).data(),
                    probs.data());
        const v1::StepResult& served = steps[t].step();
        const v1::EngineStep* mine = nullptr;
        for (const v1::EngineStep& s : served.engines()) {
          if (s.engine() == bundle.engine()) mine = &s;
        }
        ASSERT_NE(mine, nullptr) << bundle.engine();
        ASSERT_EQ(mine->probabilities_size(), (*engine)->num_classes());
        for (int k = 0; k < (*engine)->num_classes(); ++k) {
          ASSERT_EQ(mine->probabilities(k), probs[k])
              << bundle.engine() << " episode " << e << " step " << t;
        }
      }
    }
  }
}

TEST_F(GenericStreamTest, RawSamplesAreRefusedByAGenericSet) {
  std::vector<EpisodeRequest> requests = EpisodeStream(data_.episodes.at(0));
  ASSERT_GT(requests.size(), 4u);
  EpisodeRequest raw;
  raw.mutable_raw()->set_t(0.01);
  raw.mutable_raw()->mutable_laser()->set_distance_m(0.3);
  requests.insert(requests.begin() + 2, raw);
  for (size_t i = 0; i < requests.size(); ++i) requests[i].set_seq(i + 1);
  StreamResult result = RunStream(*stub_, requests);
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  std::vector<EpisodeResponse> errors =
      OfKind(result.responses, EpisodeResponse::kError);
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0].seq(), 3u);
  EXPECT_EQ(errors[0].error().code(),
            static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT));
  EXPECT_EQ(errors[0].error().field(), "raw");
  EXPECT_THAT(errors[0].error().message(), HasSubstr("manipulation/v1"));
  // The session goes on: every observation is stepped.
  EXPECT_EQ(OfKind(result.responses, EpisodeResponse::kStep).size(),
            data_.episodes.at(0).steps.size());
}

}  // namespace
}  // namespace wentwrong::testing
