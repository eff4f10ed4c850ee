#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "engine/fusion/sound.h"
#include "engine/model/bundle_file.h"
#include "gtest/gtest.h"
#include "sim/audio_synth.h"
#include "sim/random.h"
#include "sim/sound_scenes.h"

namespace wentwrong::fusion {
namespace {

using sim::SoundSceneOptions;
using sim::SoundWindow;

constexpr double kHoldout = 0.25;

SoundSceneOptions SmallScenes() {
  SoundSceneOptions o;
  o.scenes = 24;
  return o;
}

SoundTrainOptions Folds3() {
  SoundTrainOptions o;
  o.folds = 3;
  return o;
}

// One trained classifier shared by the tests (training is the slow part).
struct Trained {
  std::vector<SoundWindow> windows;
  std::unique_ptr<SoundClassifier> classifier;
};

const Trained& Shared() {
  static const Trained* trained = [] {
    auto* t = new Trained;
    const SoundOptions options;
    t->windows = sim::MakeSoundWindows(SmallScenes(), options, 11);
    auto c = SoundClassifier::Train(
        sim::SoundExamples(t->windows, kHoldout, false), options, Folds3());
    EXPECT_TRUE(c.ok()) << c.status();
    if (c.ok()) t->classifier = std::move(*c);
    return t;
  }();
  return *trained;
}

TEST(SoundClassifierTest, HeldOutAccuracy) {
  const Trained& t = Shared();
  ASSERT_NE(t.classifier, nullptr);
  const sim::SoundConfusion confusion =
      sim::EvaluateSound(*t.classifier, t.windows, kHoldout);
  std::printf("%s", confusion.Format().c_str());
  std::printf("accuracy %.3f\n", confusion.accuracy());
  EXPECT_GE(confusion.accuracy(), 0.9);
}

std::vector<std::vector<float>> HeldOutFeatures(const Trained& t) {
  std::vector<std::vector<float>> features;
  for (const SoundWindow& w : t.windows) {
    if (sim::HeldOut(w.scene, kHoldout) && w.features.has_value()) {
      features.push_back(*w.features);
    }
  }
  return features;
}

TEST(SoundClassifierTest, BundleRoundTripGivesIdenticalPredictions) {
  const Trained& t = Shared();
  ASSERT_NE(t.classifier, nullptr);
  t.classifier->set_metric("holdout_accuracy", 0.5);
  const v1::ModelBundle bundle = t.classifier->ToBundle();
  EXPECT_EQ(bundle.engine(), kSoundBundleEngine);
  EXPECT_TRUE(bundle.blobs().contains("svm"));
  EXPECT_EQ(bundle.provenance().metrics().at("holdout_accuracy"), 0.5);
  // Through the bundle file format, with a model set's classes and schema
  // as train --sound gives it.
  v1::ModelBundle in_set = bundle;
  in_set.add_classes("SAFE");
  in_set.add_classes("DIS");
  in_set.mutable_schema()->set_encoder("manipulation/v1");
  in_set.mutable_schema()->add_features()->set_name("x");
  absl::StatusOr<std::string> bytes = model::EncodeBundle(in_set);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  absl::StatusOr<v1::ModelBundle> parsed =
      model::DecodeBundle(*bytes, "sound.pb");
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  auto loaded = SoundClassifier::FromBundle(*parsed);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ((*loaded)->options().energy_threshold_dbfs,
            t.classifier->options().energy_threshold_dbfs);
  const auto features = HeldOutFeatures(t);
  ASSERT_GT(features.size(), 100u);
  for (const auto& f : features) {
    ASSERT_EQ((*loaded)->Classify(f), t.classifier->Classify(f));
  }
  // And the loaded classifier writes the same SVM and parameters back.
  const v1::ModelBundle again = (*loaded)->ToBundle();
  EXPECT_TRUE(again.blobs().at("svm") == bundle.blobs().at("svm"));
  EXPECT_EQ(again.parameters().at("feature_mean").SerializeAsString(),
            bundle.parameters().at("feature_mean").SerializeAsString());
  EXPECT_EQ(again.hyperparameters().size(), bundle.hyperparameters().size());
  for (const auto& [name, value] : bundle.hyperparameters()) {
    EXPECT_EQ(again.hyperparameters().at(name), value) << name;
  }
}

std::string FromBundleError(const v1::ModelBundle& b) {
  auto c = SoundClassifier::FromBundle(b);
  EXPECT_FALSE(c.ok());
  if (c.ok()) return "";
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  return std::string(c.status().message());
}

TEST(SoundClassifierTest, DamagedBundlesAreRefused) {
  const Trained& t = Shared();
  ASSERT_NE(t.classifier, nullptr);
  const v1::ModelBundle good = t.classifier->ToBundle();
  v1::ModelBundle b = good;
  b.set_engine("lstm");
  EXPECT_NE(FromBundleError(b).find("engine"), std::string::npos);
  b = good;
  b.mutable_hyperparameters()->erase("hop_seconds");
  EXPECT_NE(FromBundleError(b).find("hyperparameters.hop_seconds: missing"),
            std::string::npos);
  b = good;
  (*b.mutable_hyperparameters())["coefficients"] = 2.5;
  EXPECT_NE(FromBundleError(b).find("coefficients"), std::string::npos);
  b = good;
  (*b.mutable_hyperparameters())["coefficients"] = 12;  // 25 features
  EXPECT_NE(FromBundleError(b).find("feature_mean"), std::string::npos);
  b = good;
  (*b.mutable_parameters())["feature_scale"].set_values(3, 0.0f);
  EXPECT_NE(FromBundleError(b).find("feature_scale[3]"), std::string::npos);
  b = good;
  b.mutable_parameters()->erase("feature_mean");
  EXPECT_NE(FromBundleError(b).find("feature_mean: missing"),
            std::string::npos);
  b = good;
  b.mutable_blobs()->erase("svm");
  EXPECT_NE(FromBundleError(b).find("blobs.svm: missing"), std::string::npos);
  b = good;
  std::string& svm = (*b.mutable_blobs())["svm"];
  svm.resize(svm.size() / 2);  // truncated
  EXPECT_NE(FromBundleError(b).find("blobs.svm"), std::string::npos);
  b = good;
  (*b.mutable_blobs())["svm"] = "not: [an svm";
  EXPECT_NE(FromBundleError(b).find("blobs.svm"), std::string::npos);
  b = good;
  (*b.mutable_blobs())["svm"] = "%YAML:1.0\n---\nsvm:\n  a: 1\n";
  EXPECT_NE(FromBundleError(b).find("blobs.svm"), std::string::npos);
}

TEST(SoundClassifierTest, TrainRefusesBadExamples) {
  const SoundOptions o;
  auto code = [&](const std::vector<SoundExample>& e) {
    return SoundClassifier::Train(e, o, {}).status().code();
  };
  EXPECT_EQ(code({}), absl::StatusCode::kInvalidArgument);
  const std::vector<float> f(27, 1.0f);
  EXPECT_EQ(code({{f, v1::SOUND_CLASS_DROP}, {f, v1::SOUND_CLASS_DROP}}),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code({{f, v1::SOUND_CLASS_DROP}, {f, v1::SOUND_CLASS_NO_SOUND}}),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code({{f, v1::SOUND_CLASS_DROP},
                  {std::vector<float>(26, 1.0f), v1::SOUND_CLASS_EGO_NOISE}}),
            absl::StatusCode::kInvalidArgument);
  std::vector<float> nan = f;
  nan[4] = NAN;
  EXPECT_EQ(code({{f, v1::SOUND_CLASS_DROP}, {nan, v1::SOUND_CLASS_EGO_NOISE}}),
            absl::StatusCode::kInvalidArgument);
  SoundOptions bad;
  bad.hop_seconds = -1;
  EXPECT_EQ(
      SoundClassifier::Train(
          {{f, v1::SOUND_CLASS_DROP}, {f, v1::SOUND_CLASS_EGO_NOISE}}, bad, {})
          .status()
          .code(),
      absl::StatusCode::kInvalidArgument);
}

TEST(SoundClassifierTest, ClassifyFromManyThreadsAgrees) {
  const Trained& t = Shared();
  ASSERT_NE(t.classifier, nullptr);
  const auto features = HeldOutFeatures(t);
  std::vector<v1::SoundClass> expected;
  for (const auto& f : features) expected.push_back(t.classifier->Classify(f));
  std::vector<int> mismatches(4, 0);
  std::vector<std::thread> threads;
  for (int k = 0; k < 4; ++k) {
    threads.emplace_back([&, k] {
      for (int round = 0; round < 3; ++round) {
        for (size_t i = 0; i < features.size(); ++i) {
          if (t.classifier->Classify(features[i]) != expected[i]) {
            ++mismatches[k];
          }
        }
      }
    });
  }
  for (auto& th : threads) th.join();
  for (int k = 0; k < 4; ++k) EXPECT_EQ(mismatches[k], 0);
}

TEST(SoundClassifierTest, StreamClassifiesQuietDropAndEgoNoise) {
  const Trained& t = Shared();
  ASSERT_NE(t.classifier, nullptr);
  // 1 s quiet with a strong impact at 0.52 s, then 1 s of ego noise.
  sim::AudioScene scene;
  scene.ego_effort.assign(20, 0.0);
  for (int i = 10; i < 20; ++i) scene.ego_effort[i] = 0.8;
  scene.impacts.push_back({0.52, 1.0});
  sim::Rng rng(99);
  const std::vector<int16_t> pcm =
      sim::SynthesizeAudio(scene, sim::AudioSynthOptions(), rng);
  SoundStream s(t.classifier.get(), 16000);
  std::vector<float> chunk;
  for (size_t begin = 0; begin < pcm.size(); begin += 1024) {
    const size_t end = std::min(pcm.size(), begin + 1024);
    chunk.assign(pcm.begin() + begin, pcm.begin() + end);
    for (float& v : chunk) v /= 32768.0f;
    s.Push(begin / 16000.0, chunk);
  }
  std::vector<v1::SoundClass> ticks;
  for (int i = 0; i < 20; ++i)
    ticks.push_back(s.Classify(i * 0.1, (i + 1) * 0.1));
  for (int i = 0; i < 5; ++i)
    EXPECT_EQ(ticks[i], v1::SOUND_CLASS_NO_SOUND) << i;
  EXPECT_EQ(ticks[5], v1::SOUND_CLASS_DROP);
  int ego = 0;
  for (int i = 11; i < 20; ++i) ego += ticks[i] == v1::SOUND_CLASS_EGO_NOISE;
  EXPECT_GE(ego, 8);
}

}  // namespace
}  // namespace wentwrong::fusion
