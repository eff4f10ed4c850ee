// wentwrong replay: streams recorded episodes to a running wentwrongd and
// prints, per episode, the truth beside every engine's verdict, the
// consensus, the detection and the evidence; then a summary. --raw streams
// each episode's raw form (raw/<id>.rawpb and derived plan events) instead;
// --compare-raw runs both forms through in-process sessions and prints how
// often they agree (raw_agreement.h).
#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "clients/cli/channel_flags.h"
#include "clients/cli/commands.h"
#include "clients/cli/raw_agreement.h"
#include "clients/cli/replay_failover.h"
#include "clients/cpp/episode_client.h"
#include "clients/cpp/episode_requests.h"
#include "clients/cpp/resilient_stream.h"
#include "common/flags.h"
#include "engine/data/dataset.h"
#include "engine/data/raw_stream.h"

namespace wentwrong::cli {
namespace {

namespace fs = std::filesystem;

struct ReplayFlags {
  std::string server;
  std::string model_set;
  std::string engines;
  std::string robot_id;
  std::string site;
  bool realtime = false;
  double speed = 1;
  int64_t parallel = 1;
  bool plan_events = false;
  bool identify_at_end_only = false;
  double deadline = 0;
  double connect_timeout = 10;
  bool raw = false;
  double raw_batch_seconds = client::kRawBatchSeconds;
  bool compare_raw = false;
  std::string models = "models";
  RetryFlags retry;
  std::string answers_out;
  ChannelFlags channel;
};

void AddFlags(FlagSet& flags, ReplayFlags* f) {
  AddChannelFlags(flags, &f->channel);
  flags.AddString("server", &f->server,
                  "wentwrongd's gRPC address HOST:PORT, or several "
                  "comma-separated: a broken stream is resumed on the next "
                  "(not with --compare-raw)");
  AddRetryFlags(flags, &f->retry);
  flags.AddString("answers-out", &f->answers_out,
                  "write one JSON line per answer received to this file "
                  "(episode, seq, kind, step or cause, attempt)");
  flags.AddString("model-set", &f->model_set,
                  "model set to use (empty: the server's default)");
  flags.AddString("engines", &f->engines,
                  "engines, comma-separated (empty or all: every engine)");
  flags.AddString("robot-id", &f->robot_id,
                  "Start.robot_id of every episode, for the server's history");
  flags.AddString("site", &f->site,
                  "Start.site of every episode, for the server's history");
  flags.AddBool("realtime", &f->realtime,
                "send observations at their recorded times");
  flags.AddDouble("speed", &f->speed, "speed factor of --realtime");
  flags.AddInt("parallel", &f->parallel, "episodes streamed at once");
  flags.AddBool("plan-events", &f->plan_events,
                "send plan events derived from the recorded actions");
  flags.AddBool("identify-at-end-only", &f->identify_at_end_only,
                "identify at End only, not at the first detection");
  flags.AddDouble("deadline", &f->deadline,
                  "deadline of each episode's stream, seconds (0: none)");
  flags.AddDouble("connect-timeout", &f->connect_timeout,
                  "seconds to wait for the server to accept a connection");
  flags.AddBool("raw", &f->raw,
                "stream each episode's raw form: raw/<id>.rawpb and plan "
                "events derived from the recorded actions");
  flags.AddDouble("raw-batch-seconds", &f->raw_batch_seconds,
                  "--raw: send the samples of each window of this many "
                  "seconds as one raw_batch (0: one request per sample)");
  flags.AddBool("compare-raw", &f->compare_raw,
                "no server: run the fused and the raw form of every episode "
                "through in-process sessions on --models and print their "
                "agreement");
  flags.AddString("models", &f->models,
                  "--compare-raw: folder of <name>/<version>/ model sets");
}

// The bool flags of replay: they take no separate value.
const std::set<std::string>& BoolFlags() {
  static const std::set<std::string> kBool = {
      "realtime", "plan-events", "identify-at-end-only",
      "raw",      "compare-raw", "help"};
  return kBool;
}

// Separates the one positional argument from the flags.
absl::Status SplitPositional(const Args& args, Args* flags,
                             std::vector<std::string>* positional) {
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (arg.compare(0, 2, "--") != 0 && arg != "-h") {
      positional->push_back(arg);
      continue;
    }
    flags->push_back(arg);
    const std::string name = arg.substr(2);
    const bool takes_value = name.find('=') == std::string::npos &&
                             !BoolFlags().count(name) &&
                             name.compare(0, 2, "no") != 0 && arg != "-h";
    if (takes_value && i + 1 < args.size()) flags->push_back(args[++i]);
  }
  if (positional->size() > 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "one data set or episode file expected, got ", positional->size(),
        " (\"", (*positional)[0], "\", \"", (*positional)[1], "\", ...)"));
  }
  return absl::OkStatus();
}

// A data set folder, or one episodes/<id>.jsonl file inside one.
absl::StatusOr<Dataset> LoadEpisodes(const fs::path& path) {
  if (fs::is_directory(path)) return ReadDataset(path);
  if (!fs::is_regular_file(path) || path.extension() != ".jsonl" ||
      path.parent_path().filename() != "episodes") {
    return absl::InvalidArgumentError(absl::StrCat(
        path.string(),
        ": neither a data set folder nor an episodes/<id>.jsonl file"));
  }
  absl::StatusOr<Dataset> dataset =
      ReadDataset(path.parent_path().parent_path());
  if (!dataset.ok()) return dataset.status();
  const std::string id = path.stem().string();
  std::vector<Episode> kept;
  for (Episode& e : dataset->episodes) {
    if (e.info.id() == id) kept.push_back(std::move(e));
  }
  if (kept.empty()) {
    return absl::NotFoundError(absl::StrCat(path.string(), ": episode \"", id,
                                            "\" is not in the manifest"));
  }
  dataset->episodes = std::move(kept);
  return dataset;
}

struct Outcome {
  absl::StatusOr<client::EpisodeAnswers> answers;
  std::vector<client::StreamAttempt> attempts;  // the streams it took
  bool failed() const {
    return !answers.ok() || !answers->status.ok() || !answers->errors.empty() ||
           answers->final_identification() == nullptr;
  }
};

// Per-engine and detection tallies for the summary.
struct Summary {
  struct EngineTally {
    int right = 0, total = 0, onsets = 0;
    double onset_error = 0;
  };
  std::vector<std::string> order;  // engines as first seen, then consensus
  std::map<std::string, EngineTally> engines;
  int streamed = 0, failed = 0;
  int anomalous = 0, detected = 0, safe = 0, false_alarms = 0;

  EngineTally& Tally(const std::string& name) {
    if (!engines.count(name)) order.push_back(name);
    return engines[name];
  }
};

std::string Onset(const v1::EngineVerdict& v) {
  if (!v.has_onset_t()) return "-";
  return absl::StrFormat("%.2f s (step %d)", v.onset_t(), v.onset_step());
}

std::string SourceName(v1::Detection::Source source) {
  switch (source) {
    case v1::Detection::SOURCE_NOMINAL_MODEL:
      return "nominal model";
    case v1::Detection::SOURCE_EXPECTATION:
      return "expectation";
    case v1::Detection::SOURCE_ROBOT:
      return "robot";
    default:
      return "unspecified";
  }
}

std::string Truth(const Episode& e) {
  std::string truth = e.info.cause();
  if (e.info.has_onset_t()) {
    absl::StrAppendFormat(&truth, " at %.2f s (step %d)", e.info.onset_t(),
                          e.info.onset_step());
  }
  return truth;
}

void PrintVerdicts(const Episode& e, const v1::Identification& id,
                   Summary& summary) {
  std::printf("  %-10s %-8s %-20s %-6s %s\n", "engine", "cause", "onset",
              "conf", "label");
  for (const v1::EngineVerdict& v : id.verdicts()) {
    const bool agrees = v.cause() == e.info.cause();
    std::printf("  %-10s %-8s %-20s %-6.2f %s\n", v.engine().c_str(),
                v.cause().c_str(), Onset(v).c_str(), v.confidence(),
                agrees ? "agrees" : "disagrees");
    Summary::EngineTally& tally = summary.Tally(v.engine());
    ++tally.total;
    tally.right += agrees;
    if (agrees && v.has_onset_t() && e.info.has_onset_t()) {
      ++tally.onsets;
      tally.onset_error += std::fabs(v.onset_t() - e.info.onset_t());
    }
  }
}

void PrintIdentification(const Episode& e, const v1::Identification& id,
                         const std::string& safe, Summary& summary) {
  PrintVerdicts(e, id, summary);
  const bool agrees = id.cause() == e.info.cause();
  Summary::EngineTally& consensus = summary.Tally("consensus");
  ++consensus.total;
  consensus.right += agrees;
  std::printf("  consensus  %s (%s)\n", id.cause().c_str(),
              agrees ? "agrees" : "disagrees");
  const bool anomalous = e.info.cause() != safe;
  if (id.has_detection()) {
    const v1::Detection& d = id.detection();
    std::printf("  detection  %s at %.2f s (step %d)%s%s\n",
                SourceName(d.source()).c_str(), d.t(), d.step(),
                d.reason().empty() ? "" : ": ", d.reason().c_str());
  } else {
    std::printf("  detection  none\n");
  }
  summary.anomalous += anomalous;
  summary.safe += !anomalous;
  summary.detected += anomalous && id.has_detection();
  summary.false_alarms += !anomalous && id.has_detection();
  if (id.evidence_size() == 0) std::printf("  evidence   none\n");
  for (const v1::Evidence& ev : id.evidence()) {
    std::printf("  evidence   %s\n", ev.text().c_str());
  }
}

void PrintEpisode(const Episode& e, const Outcome& outcome,
                  const std::string& safe, Summary& summary) {
  std::printf("%s (%s, %zu steps)  truth %s\n", e.info.id().c_str(),
              e.info.scenario().c_str(), e.steps.size(), Truth(e).c_str());
  outcome.failed() ? ++summary.failed : ++summary.streamed;
  if (!outcome.answers.ok()) {
    std::printf("  not streamed: %s\n",
                std::string(outcome.answers.status().message()).c_str());
    return;
  }
  const client::EpisodeAnswers& a = *outcome.answers;
  for (const v1::EpisodeResponse& r : a.errors) {
    std::printf("  refused seq %llu: code %d, %s: %s\n",
                static_cast<unsigned long long>(r.seq()), r.error().code(),
                r.error().field().c_str(), r.error().message().c_str());
  }
  for (size_t i = 0; i + 1 < outcome.attempts.size(); ++i) {
    const client::StreamAttempt& broken = outcome.attempts[i];
    std::printf(
        "  stream %zu to %s broke after %llu answers (%d: %s)%s\n", i + 1,
        broken.target.c_str(), static_cast<unsigned long long>(broken.answers),
        broken.status.error_code(), broken.status.error_message().c_str(),
        i + 2 < outcome.attempts.size() || a.status.ok() ? "; resumed" : "");
  }
  if (!a.status.ok()) {
    std::printf("  stream failed (%d): %s\n", a.status.error_code(),
                a.status.error_message().c_str());
  }
  const v1::Identification* id = a.final_identification();
  if (id == nullptr) {
    std::printf("  no identification at End\n");
    return;
  }
  const std::string model =
      a.has_session
          ? absl::StrCat(a.session.model_set(), "/", a.session.model_version())
          : "?";
  std::printf("  %llu steps answered, model %s\n",
              static_cast<unsigned long long>(a.steps_answered), model.c_str());
  PrintIdentification(e, *id, safe, summary);
}

void PrintSummary(const Summary& s) {
  std::printf("\n== summary: %d episodes streamed, %d failed\n", s.streamed,
              s.failed);
  std::printf("  %-10s %-20s %s\n", "engine", "cause accuracy",
              "mean |onset error| (right cause)");
  for (const std::string& name : s.order) {
    const Summary::EngineTally& t = s.engines.at(name);
    const std::string accuracy =
        absl::StrFormat("%d/%d (%.1f%%)", t.right, t.total,
                        t.total > 0 ? 100.0 * t.right / t.total : 0.0);
    const std::string onset =
        t.onsets > 0 ? absl::StrFormat("%.2f s over %d episodes",
                                       t.onset_error / t.onsets, t.onsets)
                     : "-";
    std::printf("  %-10s %-20s %s\n", name.c_str(), accuracy.c_str(),
                onset.c_str());
  }
  std::printf(
      "  detection: %d/%d anomalous episodes detected (%.1f%%); %d/%d safe "
      "episodes flagged\n",
      s.detected, s.anomalous,
      s.anomalous > 0 ? 100.0 * s.detected / s.anomalous : 0.0, s.false_alarms,
      s.safe);
}

// Streams every episode on `parallel` threads and hands each outcome to
// `print` in data set order as soon as it and those before it are done.
template <typename Requests, typename Stream, typename Print>
void StreamAll(const Dataset& dataset, Requests requests_of, Stream stream,
               int parallel, Print print) {
  const size_t n = dataset.episodes.size();
  std::vector<std::optional<Outcome>> outcomes(n);
  std::mutex mu;
  std::condition_variable cv;
  size_t next = 0;
  auto work = [&] {
    while (true) {
      size_t i;
      {
        std::lock_guard<std::mutex> lock(mu);
        if (next >= n) return;
        i = next++;
      }
      absl::StatusOr<std::vector<v1::EpisodeRequest>> requests =
          requests_of(dataset.episodes[i]);
      Outcome outcome = requests.ok() ? stream(dataset.episodes[i], *requests)
                                      : Outcome{requests.status(), {}};
      std::lock_guard<std::mutex> lock(mu);
      outcomes[i] = std::move(outcome);
      cv.notify_all();
    }
  };
  std::vector<std::thread> workers;
  for (size_t w = 0; w < std::min<size_t>(parallel, n); ++w) {
    workers.emplace_back(work);
  }
  for (size_t i = 0; i < n; ++i) {
    std::unique_lock<std::mutex> lock(mu);
    cv.wait(lock, [&] { return outcomes[i].has_value(); });
    lock.unlock();
    print(dataset.episodes[i], *outcomes[i]);
  }
  for (std::thread& w : workers) w.join();
}

int Usage(const FlagSet& flags, const std::string& problem) {
  std::fprintf(stderr, "wentwrong replay: %s\n\n%s", problem.c_str(),
               flags.Usage().c_str());
  return 2;
}

absl::Status CheckFlags(const ReplayFlags& f) {
  if (f.parallel < 1 || f.parallel > 1024) {
    return absl::InvalidArgumentError("--parallel: must be 1 .. 1024");
  }
  if (!(f.speed > 0)) return absl::InvalidArgumentError("--speed: must be > 0");
  if (!(f.raw_batch_seconds >= 0 && f.raw_batch_seconds <= 60)) {
    return absl::InvalidArgumentError("--raw-batch-seconds: must be 0 .. 60");
  }
  if (f.deadline < 0) {
    return absl::InvalidArgumentError("--deadline: must be >= 0");
  }
  if (!(f.connect_timeout > 0)) {
    return absl::InvalidArgumentError("--connect-timeout: must be > 0");
  }
  if (f.compare_raw && !f.server.empty()) {
    return absl::InvalidArgumentError(
        "--compare-raw runs in-process sessions; it takes --models, not "
        "--server");
  }
  if (!f.compare_raw && f.server.empty()) {
    return absl::InvalidArgumentError("missing required flag --server");
  }
  return absl::OkStatus();
}

client::EpisodeRequestOptions RequestOptions(const ReplayFlags& f) {
  client::EpisodeRequestOptions o;
  o.model_set = f.model_set;
  o.robot_id = f.robot_id;
  o.site = f.site;
  if (!f.engines.empty() && f.engines != "all") {
    o.engines = absl::StrSplit(f.engines, ',', absl::SkipEmpty());
  }
  o.plan_events = f.plan_events;
  o.start_options.set_identify_at_end_only(f.identify_at_end_only);
  o.raw_batch_seconds = f.raw_batch_seconds;
  return o;
}

}  // namespace

int RunReplay(const Args& args) {
  ReplayFlags f;
  FlagSet flags(
      "wentwrong replay --server HOST:PORT DATASET_DIR|EPISODE_FILE "
      "[flags]\n\nStreams recorded episodes to wentwrongd and prints every "
      "engine's verdict beside the truth.\nExit code: 0 every episode "
      "streamed and identified, 1 a stream failed or a request was "
      "refused, 2 usage.");
  AddFlags(flags, &f);
  Args flag_args;
  std::vector<std::string> positional;
  absl::Status s = SplitPositional(args, &flag_args, &positional);
  if (s.ok()) s = flags.Parse(flag_args);
  if (flags.help_requested()) {
    std::printf("%s", flags.Usage().c_str());
    return 0;
  }
  if (s.ok()) s = CheckFlags(f);
  if (!s.ok()) return Usage(flags, std::string(s.message()));
  if (positional.empty()) {
    return Usage(flags, "a data set folder or episode file is required");
  }
  absl::StatusOr<Dataset> dataset = LoadEpisodes(positional[0]);
  if (!dataset.ok()) {
    std::fprintf(stderr, "wentwrong replay: %s\n",
                 std::string(dataset.status().message()).c_str());
    return 1;
  }
  const fs::path dir =
      fs::is_directory(positional[0])
          ? fs::path(positional[0])
          : fs::path(positional[0]).parent_path().parent_path();
  if (f.compare_raw) {
    RawAgreementOptions agreement;
    agreement.models = f.models;
    agreement.model_set = f.model_set.empty() ? "default" : f.model_set;
    agreement.requests = RequestOptions(f);
    return RunRawAgreement(*dataset, dir, agreement);
  }
  absl::StatusOr<client::RetryOptions> retry =
      ToRetryOptions(f.server, f.retry, f.connect_timeout);
  if (!retry.ok()) return Usage(flags, std::string(retry.status().message()));
  absl::StatusOr<client::ChannelSecurity> security =
      ToChannelSecurity(f.channel);
  if (!security.ok()) {
    return Usage(flags, std::string(security.status().message()));
  }
  const int max_message_bytes = retry->max_message_bytes;
  const auto make_channel = [security = *security,
                             max_message_bytes](const std::string& target) {
    return client::MakeChannel(target, security, max_message_bytes);
  };
  retry->make_channel = make_channel;
  std::unique_ptr<AnswersLog> answers_log;
  if (!f.answers_out.empty()) {
    absl::StatusOr<std::unique_ptr<AnswersLog>> opened =
        AnswersLog::Open(f.answers_out);
    if (!opened.ok()) {
      std::fprintf(stderr, "wentwrong replay: %s\n",
                   std::string(opened.status().message()).c_str());
      return 1;
    }
    answers_log = *std::move(opened);
  }
  // Some target must take a connection before anything is streamed.
  bool connected = false;
  for (const std::string& target : retry->targets) {
    absl::StatusOr<std::shared_ptr<grpc::Channel>> channel =
        make_channel(target);
    if (!channel.ok()) {
      std::fprintf(stderr, "wentwrong replay: %s\n",
                   std::string(channel.status().message()).c_str());
      return 2;
    }
    if ((*channel)->WaitForConnected(
            std::chrono::system_clock::now() +
            std::chrono::milliseconds(
                static_cast<int64_t>(f.connect_timeout * 1000)))) {
      connected = true;
      break;
    }
  }
  if (!connected) {
    std::fprintf(stderr, "wentwrong replay: cannot connect to %s within %g s\n",
                 f.server.c_str(), f.connect_timeout);
    return 1;
  }
  client::StreamOptions stream_options;
  stream_options.realtime = f.realtime;
  stream_options.speed = f.speed;
  stream_options.deadline_seconds = f.deadline;
  stream_options.keep_steps = false;
  const std::string safe = dataset->info.classes(0);
  Summary summary;
  std::printf("== replaying %zu episodes to %s%s\n", dataset->episodes.size(),
              f.server.c_str(), f.raw ? " (raw form)" : "");
  const client::EpisodeRequestOptions request_options = RequestOptions(f);
  const auto requests_of =
      [&](const Episode& e) -> absl::StatusOr<std::vector<v1::EpisodeRequest>> {
    if (!f.raw) return client::EpisodeRequests(e, request_options);
    absl::StatusOr<std::vector<v1::RawSample>> raw =
        ReadRawStream(RawStreamPath(dir, e.info.id()));
    if (!raw.ok()) return raw.status();
    return client::RawEpisodeRequests(e, *raw, request_options);
  };
  const auto stream = [&](const Episode& e,
                          const std::vector<v1::EpisodeRequest>& requests) {
    const std::string& id = requests.front().start().episode_id().empty()
                                ? e.info.id()
                                : requests.front().start().episode_id();
    client::ResilientStream::AnswerCallback log;
    if (answers_log != nullptr) {
      log = [&](const v1::EpisodeResponse& answer, int attempt) {
        answers_log->Write(id, answer, attempt);
      };
    }
    absl::StatusOr<client::ResilientAnswers> answers =
        client::StreamEpisodeResilient(requests, stream_options, *retry, log);
    if (!answers.ok()) return Outcome{answers.status(), {}};
    return Outcome{std::move(answers->answers), std::move(answers->attempts)};
  };
  StreamAll(*dataset, requests_of, stream, static_cast<int>(f.parallel),
            [&](const Episode& e, const Outcome& outcome) {
              PrintEpisode(e, outcome, safe, summary);
              std::fflush(stdout);
            });
  PrintSummary(summary);
  if (answers_log != nullptr) {
    absl::Status closed = answers_log->Close();
    if (!closed.ok()) {
      std::fprintf(stderr, "wentwrong replay: %s\n",
                   std::string(closed.message()).c_str());
      return 1;
    }
  }
  return summary.failed > 0 ? 1 : 0;
}

}  // namespace wentwrong::cli
