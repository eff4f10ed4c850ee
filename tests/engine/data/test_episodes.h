// Small data sets built in code for the data and feature tests.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "engine/data/dataset.h"
#include "gtest/gtest.h"

namespace wentwrong::testing {

// Folders removed when the test process exits (each test runs in a process
// of its own under ctest).
class RemovedAtExit {
 public:
  static void Add(const std::filesystem::path& dir) {
    static RemovedAtExit dirs;
    dirs.dirs_.push_back(dir);
  }
  ~RemovedAtExit() {
    std::error_code ignored;
    for (const auto& dir : dirs_) std::filesystem::remove_all(dir, ignored);
  }

 private:
  std::vector<std::filesystem::path> dirs_;
};

// A fresh, empty folder under the test temporary directory, named after the
// running test and the process (several builds may run the same test at
// once), removed when the process exits.
inline std::filesystem::path FreshDir(const std::string& suffix = "") {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::filesystem::path dir =
      std::filesystem::path(::testing::TempDir()) /
      (std::string("ww_") + info->test_suite_name() + "_" + info->name() + "_" +
       std::to_string(::getpid()) + suffix);
  std::filesystem::remove_all(dir);
  RemovedAtExit::Add(dir);
  return dir;
}

inline std::string ReadText(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

inline void WriteText(const std::filesystem::path& path,
                      const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
}

// Replaces line `line` (1-based) of the file with `text`.
inline void ReplaceLine(const std::filesystem::path& path, int line,
                        const std::string& text) {
  std::istringstream in(ReadText(path));
  std::string out, current;
  for (int n = 1; std::getline(in, current); ++n) {
    out += (n == line ? text : current) + "\n";
  }
  WriteText(path, out);
}

inline v1::DatasetInfo ManipulationInfo() {
  v1::DatasetInfo info;
  info.set_name("tiny");
  for (const char* c : {"SAFE", "LOC", "DIS", "UNB"}) info.add_classes(c);
  info.set_observation_kind(kManipulationKind);
  return info;
}

inline v1::ObjectBelief* AddObject(v1::ManipulationObservation* m,
                                   const std::string& id,
                                   v1::Existence existence, double x, double y,
                                   double z) {
  v1::ObjectBelief* o = m->add_objects();
  o->set_id(id);
  o->set_type("block");
  o->set_existence(existence);
  o->mutable_position()->set_x(x);
  o->mutable_position()->set_y(y);
  o->mutable_position()->set_z(z);
  return o;
}

// A pick-up of "cube" with a "milk" bystander; from step `anomaly_from`
// on (if >= 0) the steps carry `cause` and the cube slides away (LOC-like).
inline Episode PickEpisode(const std::string& id, int steps,
                           const std::string& cause = "SAFE",
                           int anomaly_from = -1) {
  Episode e;
  e.info.set_id(id);
  e.info.set_scenario("pick");
  e.info.set_cause(cause);
  e.info.set_steps(steps);
  if (anomaly_from >= 0) {
    e.info.set_onset_step(anomaly_from);
    e.info.set_onset_t(0.1 * anomaly_from);
  }
  for (int t = 0; t < steps; ++t) {
    v1::EpisodeStep& step = e.steps.emplace_back();
    const bool anomalous = anomaly_from >= 0 && t >= anomaly_from;
    step.set_label(anomalous ? cause : "SAFE");
    v1::Observation* obs = step.mutable_observation();
    obs->set_t(0.1 * t);
    v1::ManipulationObservation* m = obs->mutable_manipulation();
    m->set_laser_distance_m(0.5 - 0.01 * t);
    m->set_gripper(t % 4 < 2 ? v1::GRIPPER_STATE_OPEN
                             : v1::GRIPPER_STATE_CLOSED);
    m->set_finger_position(t % 4 < 2 ? 100 : 10 + t);
    m->set_gripper_force(t % 4 < 2 ? 0 : 20 + 0.5 * t);
    m->set_sound(t % 3 == 0 ? v1::SOUND_CLASS_EGO_NOISE
                            : v1::SOUND_CLASS_NO_SOUND);
    m->mutable_action()->set_type(v1::ACTION_TYPE_PICK_UP);
    m->mutable_action()->set_phase(1 + t % 5);
    m->mutable_action()->set_target("cube");
    AddObject(m, "cube", t % 5 == 2 ? v1::EXISTENCE_UNKNOWN : v1::EXISTENCE_YES,
              0.4 + (anomalous ? 0.02 * (t - anomaly_from + 1) : 0.0), 0.1,
              0.05);
    AddObject(m, "milk", v1::EXISTENCE_YES, 0.2, -0.1, 0.1);
  }
  return e;
}

inline v1::DatasetInfo GenericInfo() {
  v1::DatasetInfo info;
  info.set_name("generic");
  info.add_classes("OK");
  info.add_classes("JAM");
  info.set_observation_kind(kGenericKind);
  info.add_numeric_names("current");
  info.add_numeric_names("speed");
  v1::CategoricalColumn* mode = info.add_categorical();
  mode->set_name("mode");
  mode->add_values("fast");
  mode->add_values("slow");
  return info;
}

inline Episode GenericEpisode(const std::string& id, int steps) {
  Episode e;
  e.info.set_id(id);
  e.info.set_scenario("csv");
  e.info.set_cause("OK");
  e.info.set_steps(steps);
  for (int t = 0; t < steps; ++t) {
    v1::EpisodeStep& step = e.steps.emplace_back();
    step.set_label("OK");
    v1::GenericObservation* g = step.mutable_observation()->mutable_generic();
    step.mutable_observation()->set_t(t);
    (*g->mutable_numeric())["current"] = 1.5 + t;
    (*g->mutable_numeric())["speed"] = -2.0 * t;
    (*g->mutable_categorical())["mode"] = t % 2 ? "fast" : "slow";
  }
  return e;
}

}  // namespace wentwrong::testing
