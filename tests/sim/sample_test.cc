// data/sample/ is what docs/simulator.md's command makes, and `wentwrong
// simulate` writes a data set that reads back.
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>

#include <fstream>
#include <mutex>

#include "engine/data/dataset.h"
#include "engine/data/raw_stream.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "sim/simulator.h"

namespace wentwrong::sim {
namespace {

namespace fs = std::filesystem;
using ::google::protobuf::util::MessageDifferencer;

fs::path SourceDir() {
  const char* dir = std::getenv("WENTWRONG_SOURCE_DIR");
  return dir == nullptr ? fs::current_path() : fs::path(dir);
}

// The plan of the documented command:
//   wentwrong simulate --out data/sample --seed 4 --name sample
//     --episodes-dis 2 --episodes-loc 2 --episodes-tower 3
//     --unb-fraction 0.67 --safe 1 --safe-scenarios push,pick
SimulationPlan SamplePlan() {
  SimulationPlan plan;
  plan.dis = 2;
  plan.loc = 2;
  plan.tower = 3;
  plan.unb_fraction = 0.67;
  plan.safe_per_scenario = 1;
  plan.safe_scenarios = {Scenario::kPush, Scenario::kPick};
  plan.name = "sample";
  return plan;
}

TEST(SampleDataTest, ShippedSampleIsWhatTheDocumentedCommandMakes) {
#ifndef WENTWRONG_BUILT_AS_THE_SAMPLE_WAS
  GTEST_SKIP() << "data/sample/ is pinned to the release build's floating "
                  "point (GCC, -O3); this build's simulator rounds otherwise";
#endif
  auto shipped = ReadDataset(SourceDir() / "data" / "sample");
  ASSERT_TRUE(shipped.ok()) << shipped.status();
  auto made = SimulateDataset(SamplePlan(), SimulatorOptions(), 4);
  ASSERT_TRUE(made.ok()) << made.status();
  EXPECT_EQ(shipped->info.name(), "sample");
  EXPECT_EQ(shipped->info.classes_size(), 4);
  ASSERT_EQ(shipped->episodes.size(), made->episodes.size());
  for (size_t i = 0; i < made->episodes.size(); ++i) {
    const Episode& a = shipped->episodes[i];
    const Episode& b = made->episodes[i];
    EXPECT_TRUE(MessageDifferencer::Equals(a.info, b.info)) << a.info.id();
    ASSERT_EQ(a.steps.size(), b.steps.size()) << a.info.id();
    for (size_t t = 0; t < a.steps.size(); ++t) {
      MessageDifferencer differ;
      std::string report;
      differ.ReportDifferencesToString(&report);
      ASSERT_TRUE(differ.Compare(a.steps[t], b.steps[t]))
          << a.info.id() << " step " << t << ": " << report;
    }
  }
}

TEST(SampleDataTest, SampleHasEveryCauseAndStaysSmall) {
  const fs::path dir = SourceDir() / "data" / "sample";
  auto shipped = ReadDataset(dir);
  ASSERT_TRUE(shipped.ok()) << shipped.status();
  std::map<std::string, int> causes;
  for (const Episode& e : shipped->episodes) ++causes[e.info.cause()];
  EXPECT_EQ(causes["LOC"], 2);
  EXPECT_EQ(causes["DIS"], 2);
  EXPECT_EQ(causes["UNB"], 2);
  EXPECT_EQ(causes["SAFE"], 3);
  uintmax_t bytes = 0;
  for (const auto& f : fs::recursive_directory_iterator(dir)) {
    if (f.is_regular_file()) bytes += f.file_size();
  }
  EXPECT_LT(bytes, 2u << 20);
}

// The wentwrong binary: in $WENTWRONG_BIN_DIR, else in the build tree's
// bin/ beside this test's tests/ folder.
fs::path WentwrongBinary() {
  const char* bin = std::getenv("WENTWRONG_BIN_DIR");
  if (bin != nullptr) return fs::path(bin) / "wentwrong";
  return fs::read_symlink("/proc/self/exe").parent_path().parent_path() /
         "bin" / "wentwrong";
}

TEST(SimulateCommandTest, WritesADataSetThatReadsBack) {
  const fs::path wentwrong = WentwrongBinary();
  ASSERT_TRUE(fs::exists(wentwrong))
      << wentwrong << " is missing: build the wentwrong binary first";
  const fs::path out =
      fs::temp_directory_path() / ("ww_sim_cmd_" + std::to_string(::getpid()));
  fs::remove_all(out);
  const std::string command =
      wentwrong.string() + " simulate --out " + out.string() +
      " --seed 3 --episodes-dis 1 --episodes-loc 1 --episodes-tower 1"
      " --unb-fraction 1 --safe 1 --safe-scenarios tower --threads 2 > " +
      (out.string() + ".txt");
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
  auto d = ReadDataset(out);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->episodes.size(), 4u);
  // The source remakes the set; the thread count does not change it.
  EXPECT_EQ(d->info.source(),
            "wentwrong simulate --seed 3 --episodes-dis 1 --episodes-loc 1 "
            "--episodes-tower 1 --unb-fraction 1 --safe 1 --safe-scenarios "
            "tower");
  // A bad flag value is a usage error naming the flag.
  const std::string bad = wentwrong.string() + " simulate --out " +
                          out.string() + " --safe-scenarios swim 2> " +
                          (out.string() + ".err");
  EXPECT_EQ(WEXITSTATUS(std::system(bad.c_str())), 2);
  fs::remove_all(out);
  fs::remove(out.string() + ".txt");
  fs::remove(out.string() + ".err");
}

std::string FileBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// Every file under `dir` but raw/, by path relative to it.
std::map<std::string, std::string> FusedFiles(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& f : fs::recursive_directory_iterator(dir)) {
    const fs::path rel = fs::relative(f.path(), dir);
    if (!f.is_regular_file() || *rel.begin() == "raw") continue;
    files[rel.string()] = FileBytes(f.path());
  }
  return files;
}

// --raw adds raw/<id>.rawpb for every episode, what MakeRawStreams makes
// of it, and leaves every other file byte for byte as without it.
TEST(SimulateCommandTest, RawFlagAddsRawStreamsAndChangesNothingElse) {
  const fs::path wentwrong = WentwrongBinary();
  ASSERT_TRUE(fs::exists(wentwrong))
      << wentwrong << " is missing: build the wentwrong binary first";
  const fs::path base =
      fs::temp_directory_path() / ("ww_sim_raw_" + std::to_string(::getpid()));
  fs::remove_all(base);
  const std::string flags =
      " --seed 5 --episodes-dis 1 --episodes-loc 1 --episodes-tower 1"
      " --unb-fraction 1 --safe 0 --threads 2 > " +
      (base.string() + ".txt");
  const std::string plain = wentwrong.string() + " simulate --out " +
                            (base / "plain").string() + flags;
  const std::string raw = wentwrong.string() + " simulate --raw --out " +
                          (base / "raw").string() + flags;
  ASSERT_EQ(std::system(plain.c_str()), 0) << plain;
  ASSERT_EQ(std::system(raw.c_str()), 0) << raw;
  EXPECT_FALSE(fs::exists(base / "plain" / "raw"));
  const std::map<std::string, std::string> a = FusedFiles(base / "plain");
  const std::map<std::string, std::string> b = FusedFiles(base / "raw");
  EXPECT_EQ(a.size(), 5u);  // dataset.json, manifest and three episodes
  EXPECT_TRUE(a == b);

  SimulationPlan plan;
  plan.dis = plan.loc = plan.tower = 1;
  plan.unb_fraction = 1.0;
  std::mutex mu;
  std::map<std::string, std::vector<v1::RawSample>> expected;
  auto d = SimulateDataset(
      plan, SimulatorOptions(), 5, [&](const SimulatedEpisode& e) {
        auto samples = MakeRawStreams(e.raw_truth, RawStreamOptions(), e.seed);
        std::lock_guard<std::mutex> lock(mu);
        expected[e.episode.info.id()] = std::move(samples);
        return absl::OkStatus();
      });
  ASSERT_TRUE(d.ok()) << d.status();
  ASSERT_EQ(expected.size(), 3u);
  for (const auto& [id, samples] : expected) {
    auto read = ReadRawStream(RawStreamPath(base / "raw", id));
    ASSERT_TRUE(read.ok()) << read.status();
    ASSERT_EQ(read->size(), samples.size()) << id;
    for (size_t i = 0; i < samples.size(); ++i) {
      ASSERT_TRUE(MessageDifferencer::Equals((*read)[i], samples[i]))
          << id << " sample " << i;
    }
  }
  fs::remove_all(base);
  fs::remove(base.string() + ".txt");
}

}  // namespace
}  // namespace wentwrong::sim
