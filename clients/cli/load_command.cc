// wentwrong load: many robots streaming recorded episodes to wentwrongd at
// a fixed rate (or, with --raw, their raw sensor streams in real time);
// reports throughput, step latency, errors and, for a server on this
// machine, its CPU time per observation and per robot-second and memory per
// session. For a soak it mixes in idle, reconnecting and misbehaving
// clients, reports figures every few seconds (a CSV) and writes a JSON
// summary.
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "clients/cli/channel_flags.h"
#include "clients/cli/commands.h"
#include "clients/cpp/episode_requests.h"
#include "clients/cpp/load_generator.h"
#include "common/flags.h"
#include "engine/data/dataset.h"
#include "engine/data/raw_stream.h"
#include "nlohmann/json.hpp"

namespace wentwrong::cli {
namespace {

struct LoadFlags {
  std::string server;
  int64_t robots = 10;
  double rate = 10;
  double duration = 10;
  std::string data = "data/sample";
  int64_t server_pid = 0;
  std::string engines;
  std::string model_set;
  int64_t channels = 4;
  int64_t max_queued = 8;
  int64_t in_flight = 0;
  int64_t pacing_threads = 2;
  bool raw = false;
  double raw_batch_seconds = client::kRawBatchSeconds;
  double raw_check_hz = 100;
  double report_every = 0;
  std::string report_csv;
  std::string summary_json;
  double idle_fraction = 0;
  double misbehave_fraction = 0;
  double reconnect_fraction = 0;
  bool resume = false;
  double misbehave_pause = 1;
  double give_up_seconds = 120;
  double not_reading_seconds = 70;
  int64_t server_max_message_bytes = 4 << 20;
  ChannelFlags channel;
};

void AddFlags(FlagSet& flags, LoadFlags* f) {
  flags.AddString("server", &f->server, "wentwrongd's gRPC address HOST:PORT");
  flags.Require("server");
  AddChannelFlags(flags, &f->channel);
  flags.AddInt("robots", &f->robots, "robots streaming at once");
  flags.AddDouble("rate", &f->rate, "observations per second of each robot");
  flags.AddDouble("duration", &f->duration, "length of the run, seconds");
  flags.AddString("data", &f->data,
                  "data set whose episodes the robots stream, looped");
  flags.AddInt("server-pid", &f->server_pid,
               "the server's process id on this machine, for its CPU time "
               "and memory (0: not measured)");
  flags.AddString("engines", &f->engines,
                  "engines, comma-separated (empty or all: every engine)");
  flags.AddString("model-set", &f->model_set,
                  "model set to use (empty: the server's default)");
  flags.AddInt("channels", &f->channels,
               "gRPC connections the robots are spread over");
  flags.AddInt("max-queued-writes", &f->max_queued,
               "writes a robot may queue before it skips a tick");
  flags.AddInt("in-flight", &f->in_flight,
               "closed loop: each robot keeps this many observations "
               "unanswered, writing the next as one is answered, unpaced "
               "(--rate not used); reports the saturation throughput "
               "(0: paced at --rate)");
  flags.AddInt("pacing-threads", &f->pacing_threads,
               "threads ticking the robots (robot i on thread i mod N)");
  flags.AddBool("raw", &f->raw,
                "stream each episode's raw form (raw/<id>.rawpb, simulate "
                "--raw) in real time instead of its observations");
  flags.AddDouble("raw-batch-seconds", &f->raw_batch_seconds,
                  "--raw: send the samples of each window of this many "
                  "seconds as one raw_batch (0: one request per sample)");
  flags.AddDouble("raw-check-hz", &f->raw_check_hz,
                  "--raw: how often a second each robot writes the requests "
                  "that are due");
  flags.AddDouble("report-every", &f->report_every,
                  "seconds between interval reports (latency of the "
                  "interval, counters so far; 0: none)");
  flags.AddString("report-csv", &f->report_csv,
                  "--report-every: write the intervals to this CSV file "
                  "(empty: print them)");
  flags.AddString("summary-json", &f->summary_json,
                  "write the final figures to this JSON file (empty: none)");
  flags.AddDouble("idle-fraction", &f->idle_fraction,
                  "fraction of the robots that open a stream and go silent "
                  "until the server's idle timeout ends it");
  flags.AddDouble("misbehave-fraction", &f->misbehave_fraction,
                  "fraction of the robots that send bad requests, checking "
                  "each gets its error");
  flags.AddDouble("reconnect-fraction", &f->reconnect_fraction,
                  "fraction of the robots that cut each episode's stream "
                  "mid-way and open it again, checking its answers");
  flags.AddBool("resume", &f->resume,
                "reconnecting robots resume (StartOptions.resume) instead "
                "of starting the episode over");
  flags.AddDouble("misbehave-pause", &f->misbehave_pause,
                  "seconds a misbehaving client waits between its streams");
  flags.AddDouble("give-up-seconds", &f->give_up_seconds,
                  "seconds an idle or non-reading client waits for the "
                  "server to end its stream (set above --idle-timeout)");
  flags.AddDouble("not-reading-seconds", &f->not_reading_seconds,
                  "seconds the misbehaving client that does not read waits "
                  "before it reads (set above --idle-timeout)");
  flags.AddInt("server-max-message-bytes", &f->server_max_message_bytes,
               "the server's --max-message-bytes (the oversize misbehaviour "
               "exceeds it)");
}

// A process's CPU seconds (user + system) and resident memory.
struct ProcessSample {
  double cpu_seconds = 0;
  double rss_bytes = 0;
};

std::optional<ProcessSample> SampleProcess(int64_t pid) {
  std::ifstream stat(absl::StrCat("/proc/", pid, "/stat"));
  std::string line;
  if (!std::getline(stat, line)) return std::nullopt;
  // Fields after the command name (which may hold spaces), from field 3.
  const size_t paren = line.rfind(')');
  if (paren == std::string::npos) return std::nullopt;
  std::istringstream fields(line.substr(paren + 2));
  std::vector<std::string> f{std::istream_iterator<std::string>(fields), {}};
  if (f.size() < 13) return std::nullopt;
  ProcessSample sample;
  const double tick = static_cast<double>(sysconf(_SC_CLK_TCK));
  sample.cpu_seconds = (std::stod(f[11]) + std::stod(f[12])) / tick;
  std::ifstream status(absl::StrCat("/proc/", pid, "/status"));
  while (std::getline(status, line)) {
    if (line.compare(0, 6, "VmRSS:") == 0) {
      sample.rss_bytes = std::stod(line.substr(6)) * 1024;
    }
  }
  return sample;
}

void PrintServer(const ProcessSample& start, const ProcessSample& end,
                 const client::LoadReport& r, int64_t robots) {
  const double cpu = end.cpu_seconds - start.cpu_seconds;
  const double per_obs =
      r.observations_answered > 0 ? cpu / r.observations_answered : 0;
  std::printf(
      "server         CPU %.2f s over the run (%.1f%% of one core): "
      "%.1f us per observation\n",
      cpu, 100 * cpu / r.elapsed_seconds, per_obs * 1e6);
  const double robot_seconds = static_cast<double>(robots) * r.elapsed_seconds;
  std::printf(
      "server         CPU %.3f ms per robot-second (%lld robots x %.1f s); "
      "%.1f us per request\n",
      robot_seconds > 0 ? 1e3 * cpu / robot_seconds : 0,
      static_cast<long long>(robots), r.elapsed_seconds,
      r.requests_sent > 0 ? 1e6 * cpu / r.requests_sent : 0);
  const double per_session =
      r.open_streams_at_end > 0
          ? (end.rss_bytes - start.rss_bytes) / r.open_streams_at_end
          : 0;
  std::printf(
      "server         RSS %.1f MiB at start, %.1f MiB at the end "
      "with %d sessions open: %.1f KiB per session\n",
      start.rss_bytes / (1 << 20), end.rss_bytes / (1 << 20),
      r.open_streams_at_end, per_session / 1024);
}

void PrintReport(const client::LoadReport& r, bool raw) {
  if (raw) {
    std::printf("ticks          fused and answered %llu: %.0f per second\n",
                static_cast<unsigned long long>(r.observations_answered),
                r.observations_per_second);
  } else {
    std::printf("observations   sent %llu, answered %llu: %.0f per second\n",
                static_cast<unsigned long long>(r.observations_sent),
                static_cast<unsigned long long>(r.observations_answered),
                r.observations_per_second);
  }
  std::printf("requests       %llu sent: %.0f per second; %llu raw samples\n",
              static_cast<unsigned long long>(r.requests_sent),
              r.elapsed_seconds > 0 ? r.requests_sent / r.elapsed_seconds : 0,
              static_cast<unsigned long long>(r.raw_samples_sent));
  std::printf("step latency   p50 %.3f ms  p99 %.3f ms  max %.3f ms\n",
              r.latency_p50_seconds * 1e3, r.latency_p99_seconds * 1e3,
              r.latency_max_seconds * 1e3);
  std::printf("episodes       started %llu, completed %llu\n",
              static_cast<unsigned long long>(r.episodes_started),
              static_cast<unsigned long long>(r.episodes_completed));
  std::printf("errors         %llu refused requests, %llu failed streams\n",
              static_cast<unsigned long long>(r.request_errors),
              static_cast<unsigned long long>(r.stream_errors));
  for (const std::string& e : r.error_examples) {
    std::printf("               %s\n", e.c_str());
  }
  std::printf(
      "pacing         %llu ticks skipped (writes queued up), %llu "
      "ticks late by more than a period\n",
      static_cast<unsigned long long>(r.skipped_ticks),
      static_cast<unsigned long long>(r.late_ticks));
  if (r.ticks > 0) {
    std::printf(
        "tick lateness  %llu ticks: p50 %.3f ms  p99 %.3f ms  max %.3f ms "
        "after they were due\n",
        static_cast<unsigned long long>(r.ticks),
        r.tick_lateness_p50_seconds * 1e3, r.tick_lateness_p99_seconds * 1e3,
        r.tick_lateness_max_seconds * 1e3);
  }
}

// The reconnecting robots and the mixed-in clients, when there were any.
void PrintMix(const client::LoadReport& r) {
  if (r.reconnects > 0 || r.resumed > 0) {
    std::printf(
        "reconnects     %llu streams cut and reopened (%llu resumed, %llu "
        "resumes refused for another model version): %llu checked "
        "complete, %llu failed\n",
        static_cast<unsigned long long>(r.reconnects),
        static_cast<unsigned long long>(r.resumed),
        static_cast<unsigned long long>(r.resume_refused),
        static_cast<unsigned long long>(r.reconnects_checked),
        static_cast<unsigned long long>(r.reconnect_failures));
  }
  const client::MixReport& m = r.mix;
  if (m.idle_streams > 0 || m.misbehaved_total() > 0 || m.unexpected > 0) {
    std::printf(
        "idle clients   %llu streams ended by the server, %llu told "
        "why (--idle-timeout)\n",
        static_cast<unsigned long long>(m.idle_streams),
        static_cast<unsigned long long>(m.idle_told_why));
    std::printf("misbehaving    %llu streams got their expected error:",
                static_cast<unsigned long long>(m.misbehaved_total()));
    for (const auto& [name, count] : m.misbehaved) {
      std::printf(" %s %llu", name.c_str(),
                  static_cast<unsigned long long>(count));
    }
    std::printf("\nunexpected     %llu mixed-in client outcomes\n",
                static_cast<unsigned long long>(m.unexpected));
    for (const std::string& e : m.unexpected_examples) {
      std::printf("               %s\n", e.c_str());
    }
  }
}

constexpr char kIntervalHeader[] =
    "t_s,interval_s,answered,p50_ms,p99_ms,max_ms,open_streams,"
    "episodes_completed,request_errors,stream_errors,skipped_ticks,"
    "late_ticks,reconnects,reconnect_failures,idle_streams,idle_told_why,"
    "misbehaved,mix_unexpected";

std::string IntervalLine(const client::LoadInterval& i) {
  return absl::StrFormat(
      "%.1f,%.2f,%d,%.3f,%.3f,%.3f,%d,%d,%d,%d,%d,%d,%d,%d,%d,%d,%d,%d",
      i.t_seconds, i.seconds, i.answered, i.latency_p50_seconds * 1e3,
      i.latency_p99_seconds * 1e3, i.latency_max_seconds * 1e3, i.open_streams,
      i.episodes_completed, i.request_errors, i.stream_errors, i.skipped_ticks,
      i.late_ticks, i.reconnects, i.reconnect_failures, i.mix.idle_streams,
      i.mix.idle_told_why, i.mix.misbehaved_total(), i.mix.unexpected);
}

std::string JsonString(const std::string& text) {
  return nlohmann::json(text).dump(-1, ' ', false,
                                   nlohmann::json::error_handler_t::replace);
}

// The final figures as one JSON object (the soak script reads it).
std::string SummaryJson(const client::LoadReport& r) {
  std::string examples;
  for (const std::string& e : r.error_examples) {
    absl::StrAppend(&examples, examples.empty() ? "" : ", ", JsonString(e));
  }
  std::string mix_examples;
  for (const std::string& e : r.mix.unexpected_examples) {
    absl::StrAppend(&mix_examples, mix_examples.empty() ? "" : ", ",
                    JsonString(e));
  }
  std::string misbehaved;
  for (const auto& [name, count] : r.mix.misbehaved) {
    absl::StrAppend(&misbehaved, misbehaved.empty() ? "" : ", ",
                    JsonString(name), ": ", count);
  }
  return absl::StrCat(
      "{\"elapsed_seconds\": ", r.elapsed_seconds,
      ", \"observations_sent\": ", r.observations_sent,
      ", \"observations_answered\": ", r.observations_answered,
      ", \"observations_per_second\": ", r.observations_per_second,
      ", \"latency_p50_ms\": ", r.latency_p50_seconds * 1e3,
      ", \"latency_p99_ms\": ", r.latency_p99_seconds * 1e3,
      ", \"latency_max_ms\": ", r.latency_max_seconds * 1e3,
      ", \"episodes_started\": ", r.episodes_started,
      ", \"episodes_completed\": ", r.episodes_completed,
      ", \"request_errors\": ", r.request_errors,
      ", \"stream_errors\": ", r.stream_errors,
      ", \"skipped_ticks\": ", r.skipped_ticks,
      ", \"late_ticks\": ", r.late_ticks, ", \"ticks\": ", r.ticks,
      ", \"tick_lateness_p50_ms\": ", r.tick_lateness_p50_seconds * 1e3,
      ", \"tick_lateness_p99_ms\": ", r.tick_lateness_p99_seconds * 1e3,
      ", \"tick_lateness_max_ms\": ", r.tick_lateness_max_seconds * 1e3,
      ", \"open_streams_at_end\": ", r.open_streams_at_end,
      ", \"reconnects\": ", r.reconnects, ", \"resumed\": ", r.resumed,
      ", \"resume_refused\": ", r.resume_refused,
      ", \"reconnects_checked\": ", r.reconnects_checked,
      ", \"reconnect_failures\": ", r.reconnect_failures,
      ", \"idle_streams\": ", r.mix.idle_streams,
      ", \"idle_told_why\": ", r.mix.idle_told_why, ", \"misbehaved\": {",
      misbehaved, "}", ", \"mix_unexpected\": ", r.mix.unexpected,
      ", \"unexpected\": ", r.unexpected(), ", \"error_examples\": [", examples,
      "], \"mix_unexpected_examples\": [", mix_examples, "]}\n");
}

int Usage(const FlagSet& flags, const std::string& problem) {
  std::fprintf(stderr, "wentwrong load: %s\n\n%s", problem.c_str(),
               flags.Usage().c_str());
  return 2;
}

absl::Status CheckFlags(const LoadFlags& f) {
  if (f.robots < 1 || f.robots > 1'000'000) {
    return absl::InvalidArgumentError("--robots: must be 1 .. 1000000");
  }
  if (f.channels < 1 || f.channels > 1024) {
    return absl::InvalidArgumentError("--channels: must be 1 .. 1024");
  }
  if (f.max_queued < 1) {
    return absl::InvalidArgumentError("--max-queued-writes: must be >= 1");
  }
  if (f.in_flight < 0 || f.in_flight > f.max_queued + 1) {
    return absl::InvalidArgumentError(
        "--in-flight: must be 0 .. --max-queued-writes + 1");
  }
  if (f.in_flight > 0 && f.raw) {
    return absl::InvalidArgumentError(
        "--in-flight: the closed loop streams observations, not --raw");
  }
  if (f.pacing_threads < 1 || f.pacing_threads > 64) {
    return absl::InvalidArgumentError("--pacing-threads: must be 1 .. 64");
  }
  if (!(f.rate > 0)) return absl::InvalidArgumentError("--rate: must be > 0");
  if (!(f.duration > 0)) {
    return absl::InvalidArgumentError("--duration: must be > 0");
  }
  if (!(f.raw_batch_seconds >= 0 && f.raw_batch_seconds <= 60)) {
    return absl::InvalidArgumentError("--raw-batch-seconds: must be 0 .. 60");
  }
  if (!(f.raw_check_hz > 0 && f.raw_check_hz <= 10'000)) {
    return absl::InvalidArgumentError("--raw-check-hz: must be > 0, <= 10000");
  }
  if (f.server_pid < 0) {
    return absl::InvalidArgumentError("--server-pid: must be >= 0");
  }
  if (!(f.report_every >= 0)) {
    return absl::InvalidArgumentError("--report-every: must be >= 0");
  }
  for (const auto& [name, value] :
       {std::pair{"--idle-fraction", f.idle_fraction},
        std::pair{"--misbehave-fraction", f.misbehave_fraction},
        std::pair{"--reconnect-fraction", f.reconnect_fraction}}) {
    if (!(value >= 0 && value <= 1)) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": must be 0 .. 1"));
    }
  }
  if (!(f.misbehave_pause >= 0)) {
    return absl::InvalidArgumentError("--misbehave-pause: must be >= 0");
  }
  if (!(f.not_reading_seconds >= 0)) {
    return absl::InvalidArgumentError("--not-reading-seconds: must be >= 0");
  }
  if (!(f.give_up_seconds > 0)) {
    return absl::InvalidArgumentError("--give-up-seconds: must be > 0");
  }
  if (f.server_max_message_bytes < 1 ||
      f.server_max_message_bytes > (1 << 30)) {
    return absl::InvalidArgumentError(
        "--server-max-message-bytes: must be 1 .. 2^30");
  }
  return absl::OkStatus();
}

client::LoadOptions Options(const LoadFlags& f) {
  client::LoadOptions o;
  o.robots = static_cast<int>(f.robots);
  o.rate_hz = f.rate;
  o.duration_seconds = f.duration;
  o.channels = static_cast<int>(f.channels);
  o.model_set = f.model_set;
  if (!f.engines.empty() && f.engines != "all") {
    o.engines = absl::StrSplit(f.engines, ',', absl::SkipEmpty());
  }
  o.max_queued_writes = static_cast<int>(f.max_queued);
  o.in_flight = static_cast<int>(f.in_flight);
  o.pacing_threads = static_cast<int>(f.pacing_threads);
  o.raw_batch_seconds = f.raw_batch_seconds;
  o.raw_check_hz = f.raw_check_hz;
  o.report_every_seconds = f.report_every;
  o.idle_fraction = f.idle_fraction;
  o.misbehave_fraction = f.misbehave_fraction;
  o.reconnect_fraction = f.reconnect_fraction;
  o.resume = f.resume;
  o.mix.misbehave_pause_seconds = f.misbehave_pause;
  o.mix.give_up_seconds = f.give_up_seconds;
  o.mix.not_reading_seconds = f.not_reading_seconds;
  o.mix.server_max_message_bytes = static_cast<int>(f.server_max_message_bytes);
  return o;
}

}  // namespace

int RunLoad(const Args& args) {
  LoadFlags f;
  FlagSet flags(
      "wentwrong load --server HOST:PORT --robots N --rate HZ --duration S "
      "[flags]\n\nDrives N robots streaming episodes at HZ observations per "
      "second each.\nExit code: 0 no errors, 1 errors (any client's unexpected "
      "outcome) or nothing answered, "
      "2 usage.");
  AddFlags(flags, &f);
  absl::Status s = flags.Parse(args);
  if (flags.help_requested()) {
    std::printf("%s", flags.Usage().c_str());
    return 0;
  }
  if (s.ok()) s = CheckFlags(f);
  if (!s.ok()) return Usage(flags, std::string(s.message()));
  absl::StatusOr<Dataset> dataset = ReadDataset(f.data);
  if (!dataset.ok()) {
    std::fprintf(stderr, "wentwrong load: %s\n",
                 std::string(dataset.status().message()).c_str());
    return 1;
  }
  client::LoadOptions options = Options(f);
  absl::StatusOr<client::ChannelSecurity> security =
      ToChannelSecurity(f.channel);
  if (!security.ok()) {
    return Usage(flags, std::string(security.status().message()));
  }
  options.security = *std::move(security);
  std::optional<ProcessSample> start, end;
  if (f.server_pid > 0) {
    options.on_start = [&] { start = SampleProcess(f.server_pid); };
    options.on_end = [&](int) { end = SampleProcess(f.server_pid); };
  }
  std::FILE* csv = nullptr;
  if (f.report_every > 0) {
    if (!f.report_csv.empty()) {
      csv = std::fopen(f.report_csv.c_str(), "w");
      if (csv == nullptr) {
        std::fprintf(stderr, "wentwrong load: cannot write %s\n",
                     f.report_csv.c_str());
        return 1;
      }
    }
    std::FILE* out = csv != nullptr ? csv : stdout;
    std::fprintf(out, "%s%s\n", csv != nullptr ? "" : "interval       ",
                 kIntervalHeader);
    options.on_interval = [csv, out](const client::LoadInterval& i) {
      std::fprintf(out, "%s%s\n", csv != nullptr ? "" : "interval       ",
                   IntervalLine(i).c_str());
      std::fflush(out);
    };
  }
  std::vector<std::vector<v1::RawSample>> raw;
  if (f.raw) {
    for (const Episode& e : dataset->episodes) {
      absl::StatusOr<std::vector<v1::RawSample>> stream =
          ReadRawStream(RawStreamPath(f.data, e.info.id()));
      if (!stream.ok()) {
        std::fprintf(stderr, "wentwrong load: %s\n",
                     std::string(stream.status().message()).c_str());
        return 1;
      }
      raw.push_back(std::move(*stream));
    }
    std::printf(
        "== load: %lld robots streaming raw samples in real time (%s) for "
        "%g s against %s (%lld channels, %zu episodes looped)\n",
        static_cast<long long>(f.robots),
        f.raw_batch_seconds > 0
            ? absl::StrFormat("batches of %g s", f.raw_batch_seconds).c_str()
            : "one request per sample",
        f.duration, f.server.c_str(), static_cast<long long>(f.channels),
        dataset->episodes.size());
  } else if (f.in_flight > 0) {
    std::printf(
        "== load: %lld robots in closed loop, %lld observations in flight "
        "each, for %g s against %s (%lld channels, %zu episodes looped)\n",
        static_cast<long long>(f.robots), static_cast<long long>(f.in_flight),
        f.duration, f.server.c_str(), static_cast<long long>(f.channels),
        dataset->episodes.size());
  } else {
    std::printf(
        "== load: %lld robots at %g Hz for %g s against %s (%lld "
        "channels, %zu episodes looped)\n",
        static_cast<long long>(f.robots), f.rate, f.duration, f.server.c_str(),
        static_cast<long long>(f.channels), dataset->episodes.size());
  }
  std::fflush(stdout);
  absl::StatusOr<client::LoadReport> report =
      f.raw ? client::RunRawLoad(f.server, dataset->episodes, raw, options)
            : client::RunLoad(f.server, dataset->episodes, options);
  if (csv != nullptr) std::fclose(csv);
  if (!report.ok()) {
    std::fprintf(stderr, "wentwrong load: %s\n",
                 std::string(report.status().message()).c_str());
    return 1;
  }
  PrintReport(*report, f.raw);
  PrintMix(*report);
  if (!f.summary_json.empty()) {
    std::ofstream json(f.summary_json);
    json << SummaryJson(*report);
    if (!json.good()) {
      std::fprintf(stderr, "wentwrong load: cannot write %s\n",
                   f.summary_json.c_str());
      return 1;
    }
  }
  if (f.server_pid > 0) {
    if (start.has_value() && end.has_value()) {
      PrintServer(*start, *end, *report, f.robots);
    } else {
      std::printf("server         process %lld not readable in /proc\n",
                  static_cast<long long>(f.server_pid));
    }
  }
  const bool errors = report->unexpected() > 0;
  return errors || report->observations_answered == 0 ? 1 : 0;
}

}  // namespace wentwrong::cli
