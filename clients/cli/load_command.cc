// wentwrong load: many robots streaming recorded episodes to wentwrongd at
// a fixed rate (or, with --raw, their raw sensor streams in real time);
// reports throughput, step latency, errors and, for a server on this
// machine, its CPU time per observation and per robot-second and memory per
// session.
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "clients/cpp/episode_requests.h"
#include "clients/cpp/load_generator.h"
#include "engine/data/dataset.h"
#include "engine/data/raw_stream.h"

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
  bool raw = false;
  double raw_batch_seconds = client::kRawBatchSeconds;
  double raw_check_hz = 100;
};

void AddFlags(FlagSet& flags, LoadFlags* f) {
  flags.AddString("server", &f->server, "wentwrongd's gRPC address HOST:PORT");
  flags.Require("server");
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
  flags.AddBool("raw", &f->raw,
                "stream each episode's raw form (raw/<id>.rawpb, simulate "
                "--raw) in real time instead of its observations");
  flags.AddDouble("raw-batch-seconds", &f->raw_batch_seconds,
                  "--raw: send the samples of each window of this many "
                  "seconds as one raw_batch (0: one request per sample)");
  flags.AddDouble("raw-check-hz", &f->raw_check_hz,
                  "--raw: how often a second each robot writes the requests "
                  "that are due");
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
  o.raw_batch_seconds = f.raw_batch_seconds;
  o.raw_check_hz = f.raw_check_hz;
  return o;
}

}  // namespace

int RunLoad(const Args& args) {
  LoadFlags f;
  FlagSet flags(
      "wentwrong load --server HOST:PORT --robots N --rate HZ --duration S "
      "[flags]\n\nDrives N robots streaming episodes at HZ observations per "
      "second each.\nExit code: 0 no errors, 1 errors or nothing answered, "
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
  std::optional<ProcessSample> start, end;
  if (f.server_pid > 0) {
    options.on_start = [&] { start = SampleProcess(f.server_pid); };
    options.on_end = [&](int) { end = SampleProcess(f.server_pid); };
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
  if (!report.ok()) {
    std::fprintf(stderr, "wentwrong load: %s\n",
                 std::string(report.status().message()).c_str());
    return 1;
  }
  PrintReport(*report, f.raw);
  if (f.server_pid > 0) {
    if (start.has_value() && end.has_value()) {
      PrintServer(*start, *end, *report, f.robots);
    } else {
      std::printf("server         process %lld not readable in /proc\n",
                  static_cast<long long>(f.server_pid));
    }
  }
  const bool errors = report->request_errors > 0 || report->stream_errors > 0;
  return errors || report->observations_answered == 0 ? 1 : 0;
}

}  // namespace wentwrong::cli
