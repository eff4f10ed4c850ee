// The simulator's raw sensor streams: deterministic, at their rates, in
// time order, from the same world as the fused observations, and asking
// for them changes nothing else.
#include "sim/raw_streams.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "sim/simulator.h"

namespace wentwrong::sim {
namespace {

using ::google::protobuf::util::MessageDifferencer;

// One episode of each cause: DIS, LOC and a collapsing tower.
SimulationPlan Small() {
  SimulationPlan plan;
  plan.dis = 1;
  plan.loc = 1;
  plan.tower = 1;
  plan.unb_fraction = 1.0;
  plan.safe_per_scenario = 0;
  return plan;
}

struct Simulated {
  Dataset dataset;
  std::map<std::string, SimulatedEpisode> episodes;  // by id
  // Made when first asked for (ctest runs each test in its own process).
  mutable std::map<std::string, std::vector<v1::RawSample>> raw;
};

class RawStreamsTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto* s = new Simulated;
    std::mutex mu;
    SimulatorOptions options;
    options.threads = 2;
    auto d =
        SimulateDataset(Small(), options, 11, [&](const SimulatedEpisode& e) {
          std::lock_guard<std::mutex> lock(mu);
          s->episodes[e.episode.info.id()] = e;
          return absl::OkStatus();
        });
    ASSERT_TRUE(d.ok()) << d.status();
    s->dataset = *std::move(d);
    sim_ = s;
  }
  static void TearDownTestSuite() { delete sim_; }

  // The episode's raw streams, made once.
  static const std::vector<v1::RawSample>& Raw(const SimulatedEpisode& e) {
    auto [it, made] = sim_->raw.try_emplace(e.episode.info.id());
    if (made)
      it->second = MakeRawStreams(e.raw_truth, RawStreamOptions(), e.seed);
    return it->second;
  }

  static const Simulated* sim_;
};
const Simulated* RawStreamsTest::sim_ = nullptr;

bool Same(const std::vector<v1::RawSample>& a,
          const std::vector<v1::RawSample>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!MessageDifferencer::Equals(a[i], b[i])) return false;
  }
  return true;
}

TEST_F(RawStreamsTest, SinkSeesEveryEpisodeAndChangesNothing) {
  auto plain = SimulateDataset(Small(), SimulatorOptions(), 11);
  ASSERT_TRUE(plain.ok()) << plain.status();
  ASSERT_EQ(plain->episodes.size(), sim_->dataset.episodes.size());
  ASSERT_EQ(sim_->episodes.size(), plain->episodes.size());
  for (size_t i = 0; i < plain->episodes.size(); ++i) {
    const Episode& a = plain->episodes[i];
    const Episode& b = sim_->dataset.episodes[i];
    EXPECT_TRUE(MessageDifferencer::Equals(a.info, b.info)) << a.info.id();
    ASSERT_EQ(a.steps.size(), b.steps.size());
    for (size_t t = 0; t < a.steps.size(); ++t) {
      ASSERT_TRUE(MessageDifferencer::Equals(a.steps[t], b.steps[t]))
          << a.info.id() << " step " << t;
    }
    const SimulatedEpisode& e = sim_->episodes.at(a.info.id());
    EXPECT_EQ(e.raw_truth.size(), a.steps.size()) << a.info.id();
    EXPECT_NE(e.seed, 0u);
  }
}

TEST_F(RawStreamsTest, SinkErrorIsReturned) {
  auto d = SimulateDataset(
      Small(), SimulatorOptions(), 11,
      [](const SimulatedEpisode&) { return absl::DataLossError("disk full"); });
  ASSERT_FALSE(d.ok());
  EXPECT_EQ(d.status().code(), absl::StatusCode::kDataLoss);
}

TEST_F(RawStreamsTest, DeterministicForTheSeed) {
  const SimulatedEpisode& e = sim_->episodes.begin()->second;
  const std::vector<v1::RawSample>& a = Raw(e);
  EXPECT_TRUE(Same(a, MakeRawStreams(e.raw_truth, RawStreamOptions(), e.seed)));
  EXPECT_FALSE(
      Same(a, MakeRawStreams(e.raw_truth, RawStreamOptions(), e.seed + 1)));
  EXPECT_TRUE(MakeRawStreams({}, RawStreamOptions(), 1).empty());
}

TEST_F(RawStreamsTest, RatesOrderAndAudioLength) {
  const RawStreamOptions o;
  for (const auto& [id, e] : sim_->episodes) {
    const std::vector<v1::RawSample>& raw = Raw(e);
    const size_t steps = e.raw_truth.size();
    const double duration = steps * o.step_seconds;
    std::map<int, int> count;
    double audio_next_t = 0.0;
    size_t audio_samples = 0;
    for (size_t i = 0; i < raw.size(); ++i) {
      const v1::RawSample& s = raw[i];
      ASSERT_GE(s.t(), 0.0) << id;
      ASSERT_LT(s.t(), duration) << id;
      if (i > 0) {
        const v1::RawSample& p = raw[i - 1];
        ASSERT_TRUE(p.t() < s.t() ||
                    (p.t() == s.t() && p.kind_case() <= s.kind_case()))
            << id << " sample " << i;
      }
      ++count[s.kind_case()];
      if (s.has_audio()) {
        const v1::AudioChunk& a = s.audio();
        EXPECT_EQ(a.sample_rate_hz(), 16000u);
        EXPECT_EQ(a.channels(), 1u);
        ASSERT_EQ(a.pcm16().size() % 2, 0u);
        EXPECT_NEAR(s.t(), audio_next_t, 1e-9) << id;  // contiguous
        const size_t n = a.pcm16().size() / 2;
        EXPECT_LE(n, o.audio_chunk_samples);
        audio_samples += n;
        audio_next_t = static_cast<double>(audio_samples) / 16000.0;
      }
    }
    // The audio lasts exactly as long as the episode.
    EXPECT_EQ(audio_samples, steps * 1600) << id;
    EXPECT_EQ(count[v1::RawSample::kAudio],
              static_cast<int>((steps * 1600 + 1023) / 1024));
    EXPECT_EQ(count[v1::RawSample::kObjects], static_cast<int>(steps));
    EXPECT_NEAR(count[v1::RawSample::kGripper], duration * 50.0, 1.0) << id;
    EXPECT_NEAR(count[v1::RawSample::kLaser], duration * 40.0, 1.0) << id;
  }
}

TEST_F(RawStreamsTest, CameraFramesComeJustBeforeTheirStep) {
  const RawStreamOptions o;
  const SimulatedEpisode& e = sim_->episodes.begin()->second;
  int k = 0;
  for (const v1::RawSample& s : Raw(e)) {
    if (!s.has_objects()) continue;
    const double step_t = k * o.step_seconds;
    if (k == 0) {
      EXPECT_EQ(s.t(), 0.0);
    } else {
      EXPECT_LE(s.t(), step_t - o.camera_min_lead_s + 1e-12) << k;
      EXPECT_GE(s.t(), step_t - o.camera_max_lead_s - 1e-12) << k;
    }
    EXPECT_NEAR(s.objects().camera_position().z(), 0.75, 0.01);
    ++k;
  }
}

// Readings follow the truth within their noise: the finger and force at
// the reading nearest each step time.
TEST_F(RawStreamsTest, GripperAndLaserFollowTheTruth) {
  const RawStreamOptions o;
  for (const auto& [id, e] : sim_->episodes) {
    for (const v1::RawSample& s : Raw(e)) {
      const double u = s.t() / o.step_seconds;
      const size_t k = static_cast<size_t>(std::lround(u));
      if (std::abs(u - k) > 1e-6 && k + 1 < e.raw_truth.size()) {
        // Between steps: within the range of the two neighbours.
        const size_t lo = static_cast<size_t>(u);
        const RawStepTruth& a = e.raw_truth[lo];
        const RawStepTruth& b =
            e.raw_truth[std::min(lo + 1, e.raw_truth.size() - 1)];
        if (s.has_gripper()) {
          const double f = s.gripper().finger_position();
          EXPECT_GE(f, std::min(a.finger, b.finger) - 3.0)
              << id << " " << s.t();
          EXPECT_LE(f, std::max(a.finger, b.finger) + 3.0)
              << id << " " << s.t();
          const double force = s.gripper().force_n();
          EXPECT_GE(force, 0.0);
          EXPECT_LE(force, std::max(a.force_n, b.force_n) + 2.0) << id;
          EXPECT_NEAR(s.gripper().position().z(),
                      std::clamp(s.gripper().position().z(),
                                 std::min(a.gripper.z, b.gripper.z),
                                 std::max(a.gripper.z, b.gripper.z)),
                      0.004)
              << id << " " << s.t();
        }
        if (s.has_laser()) {
          const double d = s.laser().distance_m();
          const bool dropout = d == o.laser_max_m;
          if (!dropout) {
            EXPECT_GE(d, std::min(a.laser_m, b.laser_m) - 0.012) << id;
            EXPECT_LE(d, std::max(a.laser_m, b.laser_m) + 0.012) << id;
          }
        }
      }
    }
  }
}

// Rounds as the fused observation does (1 mm).
double Mm(double v) { return std::round(v * 1000.0) / 1000.0; }

// The frames are what the world model was updated from: every template
// detection is an object the fused observation believes present at that
// step, where the detection put it (rounded); and an object believed
// present at a fresh position was detected.
TEST_F(RawStreamsTest, DetectionsMatchTheFusedBeliefs) {
  int detections = 0, fresh = 0;
  for (const Episode& episode : sim_->dataset.episodes) {
    const SimulatedEpisode& e = sim_->episodes.at(episode.info.id());
    const std::vector<v1::RawSample>& raw = Raw(e);
    std::vector<const v1::ObjectDetections*> frames;
    for (const v1::RawSample& s : raw) {
      if (s.has_objects()) frames.push_back(&s.objects());
    }
    ASSERT_EQ(frames.size(), episode.steps.size());
    for (size_t k = 0; k < episode.steps.size(); ++k) {
      const auto& objects =
          episode.steps[k].observation().manipulation().objects();
      std::map<std::string, const v1::ObjectDetection*> seen;
      for (const v1::ObjectDetection& d : frames[k]->detections()) {
        if (d.source() != v1::ObjectDetection::SOURCE_TEMPLATE) continue;
        EXPECT_GE(d.confidence(), 0.8);
        EXPECT_LE(d.confidence(), 1.0);
        EXPECT_GT(d.size().z(), 0.0);
        seen[d.id()] = &d;
      }
      for (int i = 0; i < objects.size(); ++i) {
        const v1::ObjectBelief& b = objects[i];
        auto it = seen.find(b.id());
        if (it != seen.end()) {
          ++detections;
          const v1::ObjectDetection& d = *it->second;
          EXPECT_EQ(b.existence(), v1::EXISTENCE_YES) << b.id() << " " << k;
          EXPECT_EQ(d.type(), b.type());
          EXPECT_DOUBLE_EQ(Mm(d.position().x()), b.position().x());
          EXPECT_DOUBLE_EQ(Mm(d.position().y()), b.position().y());
          EXPECT_DOUBLE_EQ(Mm(d.position().z()), b.position().z());
        }
        if (k == 0 || b.existence() != v1::EXISTENCE_YES) continue;
        const v1::ObjectBelief& before =
            episode.steps[k - 1].observation().manipulation().objects(i);
        const bool moved = before.position().x() != b.position().x() ||
                           before.position().y() != b.position().y() ||
                           before.position().z() != b.position().z();
        if (moved) {
          ++fresh;
          EXPECT_TRUE(it != seen.end())
              << episode.info.id() << " " << b.id() << " step " << k;
        }
      }
    }
  }
  EXPECT_GT(detections, 500);
  EXPECT_GT(fresh, 500);
}

TEST_F(RawStreamsTest, ClutterGivesUnknownSegmentsNearIt) {
  const RawStreamOptions o;
  int segments = 0;
  for (const auto& [id, e] : sim_->episodes) {
    const std::vector<v1::RawSample>& raw = Raw(e);
    size_t k = 0;
    for (const v1::RawSample& s : raw) {
      if (!s.has_objects()) continue;
      const RawStepTruth& truth = e.raw_truth[k++];
      for (const v1::ObjectDetection& d : s.objects().detections()) {
        if (d.source() != v1::ObjectDetection::SOURCE_SEGMENT) continue;
        ++segments;
        ASSERT_TRUE(truth.clutter) << id;
        EXPECT_TRUE(d.id().empty());
        EXPECT_TRUE(d.type().empty());
        EXPECT_GE(d.size().x(), o.segment_min_size_m);
        EXPECT_LE(d.size().z(), o.segment_max_size_m);
        EXPECT_LE(std::hypot(d.position().x() - truth.clutter_center.x,
                             d.position().y() - truth.clutter_center.y),
                  o.segment_radius_m + 1e-9);
        EXPECT_GT(d.confidence(), 0.0);
      }
    }
  }
  // The collapse is followed by seconds of clutter.
  EXPECT_GT(segments, 5);
}

// The audio as samples in [-1, 1] (the chunks are contiguous from t = 0).
std::vector<double> Audio(const std::vector<v1::RawSample>& raw) {
  std::vector<double> audio;
  for (const v1::RawSample& s : raw) {
    if (!s.has_audio()) continue;
    const std::string& pcm = s.audio().pcm16();
    for (size_t i = 0; 2 * i + 1 < pcm.size(); ++i) {
      const int16_t v =
          static_cast<int16_t>(static_cast<uint8_t>(pcm[2 * i]) |
                               (static_cast<uint8_t>(pcm[2 * i + 1]) << 8));
      audio.push_back(v / 32768.0);
    }
  }
  return audio;
}

// Peak level of `audio` (16 kHz) in [from, to) s.
double Peak(const std::vector<double>& audio, double from, double to) {
  double peak = 0.0;
  const long lo = std::max(0L, std::lround(from * 16000.0));
  const long hi =
      std::min(static_cast<long>(audio.size()), std::lround(to * 16000.0));
  for (long i = lo; i < hi; ++i) peak = std::max(peak, std::abs(audio[i]));
  return peak;
}

// Impacts sound in their step's tick window; steps without motion or any
// recent impact are quiet but for room noise.
TEST_F(RawStreamsTest, ImpactsAndEgoNoiseAreWhereTheTruthSays) {
  int impacts = 0, quiet = 0, moving = 0;
  for (const auto& [id, e] : sim_->episodes) {
    const std::vector<double> audio = Audio(Raw(e));
    const std::vector<RawStepTruth>& truth = e.raw_truth;
    for (size_t k = 0; k < truth.size(); ++k) {
      const double t = k * 0.1;
      const double peak = Peak(audio, t - 0.05, t + 0.05);
      if (truth[k].drop_impacts > 0) {
        ++impacts;
        EXPECT_GT(peak, 0.05) << id << " step " << k;
        continue;
      }
      bool recent = false, still = true;
      for (size_t j = k >= 10 ? k - 10 : 0; j <= k; ++j) {
        recent = recent || truth[j].drop_impacts > 0;
      }
      for (size_t j = k >= 1 ? k - 1 : 0;
           j <= std::min(k + 1, truth.size() - 1); ++j) {
        still = still && truth[j].ego_effort == 0.0;
      }
      if (still && !recent) {
        ++quiet;
        EXPECT_LT(peak, 0.02) << id << " step " << k;
      }
      if (truth[k].ego_effort >= 0.9 && !recent) {
        ++moving;
        EXPECT_GT(peak, 0.02) << id << " step " << k;
      }
    }
  }
  EXPECT_GE(impacts, 3);
  EXPECT_GT(quiet, 20);
  EXPECT_GT(moving, 20);
}

}  // namespace
}  // namespace wentwrong::sim
