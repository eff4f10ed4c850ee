#include "tests/service/store/store_test_util.h"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>

#include "absl/strings/str_format.h"
#include "tests/engine/data/test_episodes.h"

namespace wentwrong::testing {
namespace {

class PostgresEnvironment final : public ::testing::Environment {
 public:
  void TearDown() override { server.reset(); }
  std::unique_ptr<PostgresServer> server;
};

PostgresEnvironment* Environment() {
  static PostgresEnvironment* const environment = [] {
    auto* e = new PostgresEnvironment();
    ::testing::AddGlobalTestEnvironment(e);  // gtest owns it
    return e;
  }();
  return environment;
}

}  // namespace

PostgresServer* SharedPostgres() {
  PostgresEnvironment* environment = Environment();
  if (environment->server == nullptr) {
    auto server = std::make_unique<PostgresServer>();
    const absl::Status started = server->Start();
    EXPECT_TRUE(started.ok()) << started;
    if (!started.ok()) return nullptr;
    environment->server = std::move(server);
  }
  return environment->server.get();
}

std::string FreshStoreUrl(const std::string& kind) {
  if (kind == "sqlite") {
    return "sqlite:" + (FreshDir() / "state" / "episodes.db").string();
  }
  static std::atomic<int> next{0};
  PostgresServer* server = SharedPostgres();
  if (server == nullptr) return "postgresql://127.0.0.1:1/none";
  const std::string db = absl::StrFormat("t%d_%d", ::getpid(), next++);
  const absl::Status created = server->Psql("CREATE DATABASE " + db);
  EXPECT_TRUE(created.ok()) << created;
  return absl::StrFormat("postgresql://postgres@127.0.0.1:%d/%s",
                         server->port(), db);
}

v1::EpisodeRecord MakeRecord(const std::string& episode_id, int steps,
                             const std::string& cause, const std::string& robot,
                             const std::string& site) {
  v1::EpisodeRecord record;
  v1::Start* start = record.mutable_start();
  start->set_episode_id(episode_id);
  start->set_robot_id(robot);
  start->set_site(site);
  (*start->mutable_labels())["shift"] = "night";
  v1::SessionInfo* info = record.mutable_session();
  info->set_episode_id(episode_id);
  info->set_model_set("default");
  info->set_model_version("v1");
  for (const char* c : {"SAFE", "LOC", "DIS", "UNB"}) info->add_classes(c);
  info->add_engines("hmm");
  record.set_principal("robot-token");
  record.set_transport("stream");
  const int64_t now = std::chrono::duration_cast<std::chrono::microseconds>(
                          std::chrono::system_clock::now().time_since_epoch())
                          .count();
  record.set_started_at_us(now - 1'000'000);
  record.set_ended_at_us(now);
  for (int i = 0; i < steps; ++i) {
    v1::RecordedStep* step = record.add_steps();
    step->set_seq(static_cast<uint64_t>(i + 2));
    step->mutable_observation()->set_t(0.1 * i);
    step->mutable_observation()->mutable_manipulation()->set_laser_distance_m(
        0.2 + 0.01 * i);
    step->mutable_result()->set_step(static_cast<uint32_t>(i));
    step->mutable_result()->set_t(0.1 * i);
    step->mutable_result()->set_detected(i >= steps / 2);
  }
  v1::EpisodeResponse* answer = record.add_identifications();
  answer->set_seq(static_cast<uint64_t>(steps + 2));
  v1::Identification* id = answer->mutable_identification();
  id->set_trigger(v1::Identification::TRIGGER_END);
  id->set_cause(cause);
  id->set_steps(static_cast<uint32_t>(steps));
  id->set_t(0.1 * (steps - 1));
  record.mutable_ending()->set_kind(v1::RecordedEnding::KIND_COMPLETED);
  return record;
}

}  // namespace wentwrong::testing
