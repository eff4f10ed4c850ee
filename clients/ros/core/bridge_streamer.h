// The bridge's stream: a robot's messages (robot_message.h) through the
// EpisodeAssembler, each episode on one StreamEpisode through the resilient
// client (clients/cpp/resilient_stream.h: resumed on the next server when
// one dies; TLS and a token through RetryOptions.make_channel), and every
// answer and report handed to a publish callback as JSON (docs/ros.md,
// "What the bridge publishes"). No ROS types: the ROS 1 node subscribes
// and publishes, this does the rest.
//
// Handle and Poll are called from one thread (the node's spinner); the
// publish callback is called from that thread and from the streams' own
// threads, so it must be thread-safe (a roscpp Publisher is).
#pragma once

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "clients/cpp/resilient_stream.h"
#include "clients/ros/core/episode_assembler.h"

namespace wentwrong::ros_bridge {

// The channels the publish callback is given (the node publishes each on
// /wentwrong/<channel>).
inline constexpr char kStepChannel[] = "step";
inline constexpr char kIdentificationChannel[] = "identification";
inline constexpr char kStatusChannel[] = "status";

struct StreamerOptions {
  // The servers and the retry policy (targets required; make_channel for
  // TLS and tokens). Every field has RetryOptions' default.
  client::RetryOptions retry;
  // A mapped topic silent this long (wall time) while an episode runs is
  // reported on the status channel, once per silence. Default 2 s.
  double stale_after_s = 2.0;
  // Every mapped topic silent this long (wall time) while an episode runs:
  // the episode is ended (End sent) and that is reported. Default 10 s.
  double idle_end_s = 10.0;
  // Publish every StepResult on the step channel. Default true.
  bool publish_steps = true;
  // Episodes whose End was sent but whose stream still runs (waiting for
  // the identification, or retrying); a start beyond it waits for the
  // oldest. Default 8.
  size_t max_finishing = 8;
  // A file that gets every request sent, one JSON line each
  // ({"episode_id", "request"}: to see what the bridge made of the
  // topics). Default empty: none.
  std::string requests_log;
};

// InvalidArgument naming the option out of range: stale_after_s or
// idle_end_s not > 0, max_finishing 0 (the retry options are checked when
// an episode opens).
[[nodiscard]] absl::Status ValidateStreamerOptions(const StreamerOptions& o);

class BridgeStreamer {
 public:
  using Clock = std::chrono::steady_clock;
  // `publish(channel, json)`: one of the channels above and a JSON object
  // (docs/ros.md).
  using Publish =
      std::function<void(const std::string& channel, const std::string& json)>;
  // Logs a line (the node: ROS_WARN / ROS_INFO).
  using Log = std::function<void(bool warning, const std::string& line)>;

  BridgeStreamer(BridgeMapping mapping, StreamerOptions options,
                 Publish publish, Log log);
  BridgeStreamer(const BridgeStreamer&) = delete;
  BridgeStreamer& operator=(const BridgeStreamer&) = delete;
  // Shutdown(0) if not called.
  ~BridgeStreamer();

  // One message of any topic (unmapped ones are ignored). A malformed one
  // is counted per topic, logged and reported on the status channel with
  // its topic and what is wrong (a report per message for the first ten of
  // a topic, then one per hundred), and the episode goes on.
  void Handle(const RobotMessage& message, Clock::time_point now);
  // Reports topics gone stale, ends an episode every topic left, and
  // reports episodes whose streams ended. Call a few times a second.
  void Poll(Clock::time_point now);
  // Ends the running episode (End), waits up to `timeout_s` for every
  // stream to end, then cancels the rest.
  void Shutdown(double timeout_s);

  struct Counters {
    uint64_t episodes_started = 0;
    uint64_t episodes_finished = 0;  // the stream ended OK
    uint64_t episodes_failed = 0;    // it did not
    uint64_t malformed = 0;
    uint64_t requests_sent = 0;
  };
  Counters counters() const;
  const EpisodeAssembler& assembler() const { return assembler_; }

 private:
  struct Episode {
    std::string id;
    std::unique_ptr<client::ResilientStream> stream;
    std::thread finisher;        // calls Finish once End was sent
    std::shared_ptr<bool> done;  // set by the finisher, under mu_
    client::ResilientStream::Result result;
    std::string topics;  // the topics' counters at its end, JSON
    uint64_t late = 0;
  };

  void Send(const std::vector<v1::EpisodeRequest>& requests);
  void Open(const v1::EpisodeRequest& start);
  void StartFinishing();
  void ReportFinished(bool wait);
  void Status(const std::string& json);
  void OnAnswer(const std::string& episode_id,
                const v1::EpisodeResponse& answer);

  EpisodeAssembler assembler_;
  const StreamerOptions options_;
  const Publish publish_;
  const Log log_;

  std::unique_ptr<Episode> running_;
  std::vector<std::unique_ptr<Episode>> finishing_;
  std::map<std::string, Clock::time_point> last_seen_;  // mapped topics
  std::map<std::string, bool> reported_stale_;
  Clock::time_point episode_began_;

  std::FILE* requests_log_ = nullptr;

  mutable std::mutex mu_;
  Counters counters_;
};

}  // namespace wentwrong::ros_bridge
