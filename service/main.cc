// wentwrongd: serves anomaly identification over gRPC and HTTP.
// SIGTERM and SIGINT drain and exit 0; SIGHUP reloads the model sets.
#include <signal.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <system_error>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_format.h"
#include "common/flags.h"
#include "service/server.h"
#include "service/server_options.h"
#include "service/store/episode_store.h"

namespace {

using wentwrong::service::kMaxIdBytesLimit;
using wentwrong::service::kMaxNoteBytesLimit;
using wentwrong::service::Server;
using wentwrong::service::ServerOptions;
using wentwrong::service::SessionOptions;

struct Flags {
  std::string grpc_address;
  std::string http_address;
  std::string models;
  std::string model_set;
  std::string ready_file;
  int64_t max_sessions;
  int64_t max_steps;
  int64_t max_objects;
  int64_t max_plan_events;
  int64_t max_batch_samples;
  int64_t max_message_bytes;
  int64_t max_streams_per_connection;
  int64_t max_streams_per_token;
  double max_messages_per_second_per_connection;
  double max_messages_per_second_per_token;
  double message_burst_seconds;
  double idle_timeout;
  double drain_timeout;
  double drain_tell_timeout;
  double reload_every;
  double unknown_confidence;
  int64_t threads;
  int64_t work_threads;
  bool require_detection;
  bool weighted_consensus;
  bool engines_detect;
  std::string dashboard_dir;
  int64_t dashboard_max_watchers;
  int64_t dashboard_queue;
  int64_t dashboard_recent;
  double raw_max_wait;
  int64_t max_audio_chunk_bytes;
  int64_t max_detections;
  double raw_max_time_jump;
  double keepalive_time;
  double keepalive_timeout;
  bool keepalive_permit_without_calls;
  double min_ping_interval;
  double max_connection_idle;
  double max_connection_age;
  double max_connection_age_grace;
  std::string tls_cert;
  std::string tls_key;
  std::string tls_client_ca;
  std::string tokens_file;
  double tokens_reload_every;
  std::string metrics_address;
  int64_t resume_versions;
  std::string state_dir;
  std::string store;
  bool no_store;
  int64_t store_queue;
  int64_t store_queue_bytes;
  double store_retention;
  int64_t store_max_episode_bytes;
  double store_flush_timeout;
  std::string health_address;
  double http_header_timeout;
  int64_t http_max_header_bytes;
  double http_body_timeout;
  double http_write_timeout;
  double http_keepalive_timeout;
  int64_t http_keepalive_max_requests;
  bool adapt_online;
  int64_t adapt_queue;
  int64_t history_summary_max_buckets;
  int64_t history_summary_max_rows;
};

void Register(wentwrong::FlagSet& set, Flags& f) {
  set.AddString("grpc-address", &f.grpc_address,
                "gRPC host:port (port 0 picks a free one)");
  set.AddString("http-address", &f.http_address,
                "HTTP host:port (port 0 picks a free one; empty: no HTTP)");
  set.AddString("models", &f.models, "folder of <name>/<version>/ model sets");
  set.AddString("model-set", &f.model_set,
                "the model set of a Start without model_set");
  set.AddString("ready-file", &f.ready_file,
                "written when serving: {\"grpc_port\":N,\"http_port\":M,"
                "\"pid\":P,\"metrics_port\":K,\"health_port\":H} (empty: "
                "none)");
  set.AddInt("max-sessions", &f.max_sessions, "most sessions open at once");
  set.AddInt("max-steps", &f.max_steps, "most observations per episode");
  set.AddInt("max-objects", &f.max_objects, "most objects per observation");
  set.AddInt("max-plan-events", &f.max_plan_events,
             "most plan events per episode");
  set.AddInt("max-batch-samples", &f.max_batch_samples,
             "most raw samples in one raw_batch request");
  set.AddInt("max-message-bytes", &f.max_message_bytes,
             "largest request message (gRPC) or body (HTTP)");
  set.AddInt("max-streams-per-connection", &f.max_streams_per_connection,
             "most streams open at once on one connection (0: no limit)");
  set.AddInt("max-streams-per-token", &f.max_streams_per_token,
             "most streams open at once with one token, all clients "
             "together without tokens (0: no limit)");
  set.AddDouble("max-messages-per-second-per-connection",
                &f.max_messages_per_second_per_connection,
                "stream requests and Identify calls a second on one "
                "connection, on average (0: no limit)");
  set.AddDouble("max-messages-per-second-per-token",
                &f.max_messages_per_second_per_token,
                "stream requests and Identify calls a second with one "
                "token, on average (0: no limit)");
  set.AddDouble("message-burst-seconds", &f.message_burst_seconds,
                "a rate limit lets this many seconds' worth of messages "
                "come at once");
  set.AddDouble("idle-timeout", &f.idle_timeout,
                "seconds a stream may go without progress (0: forever)");
  set.AddDouble("drain-timeout", &f.drain_timeout,
                "seconds SIGTERM waits for running streams");
  set.AddDouble("drain-tell-timeout", &f.drain_tell_timeout,
                "seconds a drain then waits for the streams it ended to be "
                "told so");
  set.AddDouble("reload-every", &f.reload_every,
                "seconds between model reloads (0: only on SIGHUP)");
  set.AddInt("resume-versions", &f.resume_versions,
             "versions before the served one a resumed stream may still "
             "run on, loaded when first asked for (0: none)");
  set.AddDouble("unknown-confidence", &f.unknown_confidence,
                "an anomaly is UNKNOWN below this engine confidence");
  set.AddInt("threads", &f.threads, "HTTP worker threads (0: one per CPU)");
  set.AddInt("work-threads", &f.work_threads,
             "threads that start streams' sessions and make their "
             "identifications (first detection, End) off gRPC's callback "
             "threads (0: inline on them)");
  set.AddBool("require-detection", &f.require_detection,
              "with a nominal detector, an episode nothing was detected in "
              "is safe whatever the engines voted");
  set.AddBool("weighted-consensus", &f.weighted_consensus,
              "weigh each engine's verdict by the consensus weight its "
              "bundle carries (wentwrong train --tune); false: the plain "
              "majority");
  set.AddBool("engines-detect", &f.engines_detect,
              "with --require-detection, an episode also counts as detected "
              "when more than half of the engines are confident of an "
              "anomaly cause (false: the paper's gate; docs/detection.md)");
  set.AddString("dashboard-dir", &f.dashboard_dir,
                "the dashboard page's folder, served at / (default: "
                "<bin>/../dashboard when it exists; empty: no page)");
  set.AddInt("dashboard-max-watchers", &f.dashboard_max_watchers,
             "most dashboard event streams open at once");
  set.AddInt("dashboard-queue", &f.dashboard_queue,
             "step events queued per dashboard watcher before they are "
             "counted as missed");
  set.AddInt("dashboard-recent", &f.dashboard_recent,
             "recent identifications the dashboard lists");
  set.AddDouble("raw-max-wait", &f.raw_max_wait,
                "raw samples: seconds (robot time) a tick waits for late "
                "samples");
  set.AddInt("max-audio-chunk-bytes", &f.max_audio_chunk_bytes,
             "raw samples: largest audio chunk, bytes of PCM");
  set.AddInt("max-detections", &f.max_detections,
             "raw samples: most detections in one camera frame");
  set.AddDouble("raw-max-time-jump", &f.raw_max_time_jump,
                "raw samples: seconds a sample may be ahead of the newest");
  set.AddDouble("keepalive-time", &f.keepalive_time,
                "seconds a connection may be quiet before the server pings "
                "it (0: never)");
  set.AddDouble("keepalive-timeout", &f.keepalive_timeout,
                "seconds the server waits for a ping's ack before closing");
  set.AddBool("keepalive-permit-without-calls",
              &f.keepalive_permit_without_calls,
              "accept client pings on a connection without calls");
  set.AddDouble("min-ping-interval", &f.min_ping_interval,
                "seconds a client must leave between pings without data "
                "(more often: strikes, then GOAWAY)");
  set.AddDouble("max-connection-idle", &f.max_connection_idle,
                "seconds a connection may have no calls before it is closed "
                "(0: forever)");
  set.AddDouble("max-connection-age", &f.max_connection_age,
                "seconds before a connection is told to go away (GOAWAY), "
                "so that load balancers rebalance (0: forever)");
  set.AddDouble("max-connection-age-grace", &f.max_connection_age_grace,
                "seconds calls may run on a connection past its age before "
                "they are cut (0: forever)");
  set.AddString("tls-cert", &f.tls_cert,
                "PEM certificate chain: gRPC and HTTP serve TLS (needs "
                "--tls-key; empty: plaintext)");
  set.AddString("tls-key", &f.tls_key,
                "PEM private key of --tls-cert (unencrypted)");
  set.AddString("tls-client-ca", &f.tls_client_ca,
                "PEM CA certificates: clients must present a certificate "
                "one of them signed (mutual TLS; empty: none asked for)");
  set.AddString("tokens-file", &f.tokens_file,
                "bearer tokens, one '<name> <token> <scopes>' a line "
                "(docs/security.md; empty: no token checked)");
  set.AddDouble("tokens-reload-every", &f.tokens_reload_every,
                "seconds between looks at the tokens file for a change "
                "(0: never)");
  set.AddString("metrics-address", &f.metrics_address,
                "host:port serving /metrics alone (then not on "
                "--http-address; empty: on --http-address)");
  set.AddString("state-dir", &f.state_dir,
                "folder of what the server keeps (the default episode store)");
  set.AddString("store", &f.store,
                "episode store: sqlite:PATH or postgresql://... (default: "
                "sqlite:<state-dir>/episodes.db)");
  set.AddBool("no-store", &f.no_store, "record no episodes");
  set.AddBool("adapt-online", &f.adapt_online,
              "feedback on a served class updates a copy of crf-arow at "
              "once, written as a new version and reloaded (needs the store)");
  set.AddInt("adapt-queue", &f.adapt_queue,
             "--adapt-online: most feedback waiting to be applied");
  set.AddInt("store-queue", &f.store_queue,
             "most episodes waiting to be written to the store");
  set.AddInt("store-queue-bytes", &f.store_queue_bytes,
             "most bytes of episodes waiting to be written to the store");
  set.AddDouble("store-retention", &f.store_retention,
                "days recorded episodes are kept (0: forever)");
  set.AddInt("store-max-episode-bytes", &f.store_max_episode_bytes,
             "most bytes one episode's recording keeps (past it: truncated)");
  set.AddDouble("store-flush-timeout", &f.store_flush_timeout,
                "seconds a shutdown waits for the store's queue to be "
                "written");
  set.AddInt("history-summary-max-buckets", &f.history_summary_max_buckets,
             "most time buckets one /v1/history/summary may span");
  set.AddInt("history-summary-max-rows", &f.history_summary_max_rows,
             "most counts (and worst robots) one /v1/history/summary "
             "answers");
  set.AddString("health-address", &f.health_address,
                "host:port also serving /healthz and /readyz, with workers "
                "of its own (empty: on --http-address only)");
  set.AddDouble("http-header-timeout", &f.http_header_timeout,
                "seconds an HTTP request's line and headers may take to "
                "arrive (408)");
  set.AddInt("http-max-header-bytes", &f.http_max_header_bytes,
             "largest HTTP request line and headers together, bytes (431)");
  set.AddDouble("http-body-timeout", &f.http_body_timeout,
                "seconds an HTTP request body may take to arrive (408)");
  set.AddDouble("http-write-timeout", &f.http_write_timeout,
                "seconds an HTTP answer may wait for the client to read "
                "before the connection is closed");
  set.AddDouble("http-keepalive-timeout", &f.http_keepalive_timeout,
                "seconds an idle HTTP connection is kept for its next "
                "request, none while connections wait for a worker (0: one "
                "request per connection)");
  set.AddInt("http-keepalive-max-requests", &f.http_keepalive_max_requests,
             "most requests on one HTTP connection");
}

// The limits on what a client's strings may take (docs/security.md,
// "Strings"), kept apart from Flags: defaults from SessionOptions.
struct TextFlags {
  int64_t max_id_bytes;
  int64_t max_note_bytes;
  int64_t max_episode_objects;
  int64_t max_session_text_bytes;
};

TextFlags DefaultTextFlags(const SessionOptions& d) {
  return {d.max_id_bytes, d.max_note_bytes, d.max_episode_objects,
          static_cast<int64_t>(d.max_session_text_bytes)};
}

void RegisterText(wentwrong::FlagSet& set, TextFlags& f) {
  set.AddInt("max-id-bytes", &f.max_id_bytes,
             "longest name a client sends: object ids, types and on, "
             "action targets and supports, detection ids and types, "
             "generic value names and categories");
  set.AddInt("max-note-bytes", &f.max_note_bytes, "longest plan-event note");
  set.AddInt("max-episode-objects", &f.max_episode_objects,
             "most distinct object ids one episode's observations name");
  set.AddInt("max-session-text-bytes", &f.max_session_text_bytes,
             "bytes of action names and waiting plan events a session "
             "keeps");
}

absl::Status ToTextOptions(const TextFlags& f, SessionOptions* options) {
  if (f.max_id_bytes < 1 || f.max_id_bytes > kMaxIdBytesLimit) {
    return absl::InvalidArgumentError(
        absl::StrFormat("--max-id-bytes: want 1..%d", kMaxIdBytesLimit));
  }
  if (f.max_note_bytes < 1 || f.max_note_bytes > kMaxNoteBytesLimit) {
    return absl::InvalidArgumentError(
        absl::StrFormat("--max-note-bytes: want 1..%d", kMaxNoteBytesLimit));
  }
  if (f.max_episode_objects < 1 || f.max_episode_objects > 1'000'000) {
    return absl::InvalidArgumentError("--max-episode-objects: want 1..1000000");
  }
  if (f.max_session_text_bytes < 1024 ||
      f.max_session_text_bytes > (int64_t{1} << 30)) {
    return absl::InvalidArgumentError(
        "--max-session-text-bytes: want 1024..1073741824");
  }
  options->max_id_bytes = static_cast<uint32_t>(f.max_id_bytes);
  options->max_note_bytes = static_cast<uint32_t>(f.max_note_bytes);
  options->max_episode_objects = static_cast<uint32_t>(f.max_episode_objects);
  options->max_session_text_bytes =
      static_cast<uint64_t>(f.max_session_text_bytes);
  return absl::OkStatus();
}

// <dir of this binary>/../dashboard when it exists, else empty.
std::string DefaultDashboardDir() {
  std::error_code error;
  const std::filesystem::path self =
      std::filesystem::read_symlink("/proc/self/exe", error);
  if (error) return "";
  const std::filesystem::path dir =
      self.parent_path().parent_path() / "dashboard";
  return std::filesystem::is_directory(dir, error) ? dir.string() : "";
}

// The episode store's flags (docs/store.md).
absl::Status StoreOptions(const Flags& f, ServerOptions* options) {
  if (f.no_store && !f.store.empty()) {
    return absl::InvalidArgumentError("--no-store and --store: choose one");
  }
  if (f.store_queue < 1 || f.store_queue > 1'000'000) {
    return absl::InvalidArgumentError("--store-queue: want 1..1000000");
  }
  if (f.store_max_episode_bytes < 1024 ||
      f.store_max_episode_bytes > f.store_queue_bytes) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "--store-max-episode-bytes %d: want 1024 up to --store-queue-bytes "
        "(%d), so that every recording fits the queue",
        f.store_max_episode_bytes, f.store_queue_bytes));
  }
  if (!(f.store_retention >= 0 && f.store_retention <= 36500)) {
    return absl::InvalidArgumentError(
        "--store-retention: want 0 (forever) up to 36500 days");
  }
  if (!(f.store_flush_timeout >= 0 && f.store_flush_timeout <= 3600)) {
    return absl::InvalidArgumentError(
        "--store-flush-timeout: want 0..3600 seconds");
  }
  std::string url = f.store;
  if (url.empty() && !f.no_store) {
    if (f.state_dir.empty()) {
      return absl::InvalidArgumentError(
          "--state-dir is empty: name a folder, or --store URL, or "
          "--no-store");
    }
    url = "sqlite:" +
          (std::filesystem::path(f.state_dir) / "episodes.db").string();
  }
  if (!url.empty()) {
    if (absl::Status s = wentwrong::store::CheckStoreUrl(url); !s.ok()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("--store: %s", s.message()));
    }
  }
  options->store.url = url;
  options->store.queue_episodes = static_cast<uint32_t>(f.store_queue);
  options->store.queue_bytes = static_cast<uint64_t>(f.store_queue_bytes);
  options->store.retention_days = f.store_retention;
  options->recording.max_episode_bytes =
      static_cast<uint64_t>(f.store_max_episode_bytes);
  options->store_flush_timeout_s = f.store_flush_timeout;
  if (f.adapt_online && url.empty()) {
    return absl::InvalidArgumentError(
        "--adapt-online needs the episode store (not --no-store)");
  }
  if (f.adapt_queue < 1 || f.adapt_queue > 10000) {
    return absl::InvalidArgumentError("--adapt-queue: want 1..10000");
  }
  options->adapt_online = f.adapt_online;
  options->adapt_queue = static_cast<int>(f.adapt_queue);
  if (f.history_summary_max_buckets < 1 ||
      f.history_summary_max_buckets > 100'000 ||
      f.history_summary_max_rows < 1 ||
      f.history_summary_max_rows > 1'000'000) {
    return absl::InvalidArgumentError(
        "--history-summary-max-buckets: want 1..100000, "
        "--history-summary-max-rows: want 1..1000000");
  }
  options->store.summary_max_buckets =
      static_cast<uint32_t>(f.history_summary_max_buckets);
  options->store.summary_max_rows =
      static_cast<uint32_t>(f.history_summary_max_rows);
  return absl::OkStatus();
}

absl::Status ToOptions(const Flags& f, ServerOptions* options) {
  const auto positive = [](int64_t value, const char* name) {
    return value > 0 && value <= UINT32_MAX
               ? absl::OkStatus()
               : absl::InvalidArgumentError(absl::StrFormat(
                     "--%s %d: want 1..%d", name, value, UINT32_MAX));
  };
  for (const auto& [value, name] : std::vector<std::pair<int64_t, const char*>>{
           {f.max_sessions, "max-sessions"},
           {f.max_steps, "max-steps"},
           {f.max_objects, "max-objects"},
           {f.max_plan_events, "max-plan-events"},
           {f.max_batch_samples, "max-batch-samples"},
           {f.max_message_bytes, "max-message-bytes"},
           {f.dashboard_queue, "dashboard-queue"},
           {f.dashboard_recent, "dashboard-recent"},
           {f.max_audio_chunk_bytes, "max-audio-chunk-bytes"},
           {f.max_detections, "max-detections"}}) {
    if (absl::Status s = positive(value, name); !s.ok()) return s;
  }
  if (f.max_message_bytes > INT32_MAX) {
    return absl::InvalidArgumentError("--max-message-bytes: at most 2^31-1");
  }
  if (f.max_streams_per_connection < 0 ||
      f.max_streams_per_connection > UINT32_MAX ||
      f.max_streams_per_token < 0 || f.max_streams_per_token > UINT32_MAX) {
    return absl::InvalidArgumentError(
        "--max-streams-per-connection and --max-streams-per-token: want "
        "0 (no limit) or a count of streams");
  }
  if (!(f.max_messages_per_second_per_connection >= 0 &&
        f.max_messages_per_second_per_connection <= 1e9 &&
        f.max_messages_per_second_per_token >= 0 &&
        f.max_messages_per_second_per_token <= 1e9)) {
    return absl::InvalidArgumentError(
        "--max-messages-per-second-per-connection and "
        "--max-messages-per-second-per-token: want 0 (no limit) up to 1e9");
  }
  if (!(f.message_burst_seconds > 0 && f.message_burst_seconds <= 86400)) {
    return absl::InvalidArgumentError(
        "--message-burst-seconds: want more than 0, at most 86400");
  }
  if (f.threads < 0 || f.threads > 1024) {
    return absl::InvalidArgumentError("--threads: want 0..1024");
  }
  if (f.work_threads < 0 || f.work_threads > 64) {
    return absl::InvalidArgumentError("--work-threads: want 0..64");
  }
  if (f.dashboard_max_watchers < 0 || f.dashboard_max_watchers > 1024) {
    return absl::InvalidArgumentError(
        "--dashboard-max-watchers: want 0..1024 (each holds an HTTP thread)");
  }
  if (f.idle_timeout < 0 || f.drain_timeout < 0 || f.drain_tell_timeout < 0 ||
      f.reload_every < 0) {
    return absl::InvalidArgumentError(
        "--idle-timeout, --drain-timeout, --drain-tell-timeout and "
        "--reload-every must be >= 0");
  }
  if (!(f.keepalive_time >= 0 && f.keepalive_timeout > 0 &&
        f.min_ping_interval >= 0 && f.max_connection_idle >= 0 &&
        f.max_connection_age >= 0 && f.max_connection_age_grace >= 0)) {
    return absl::InvalidArgumentError(
        "--keepalive-time, --min-ping-interval, --max-connection-idle, "
        "--max-connection-age and --max-connection-age-grace must be >= 0, "
        "--keepalive-timeout > 0");
  }
  if (f.tls_cert.empty() != f.tls_key.empty()) {
    return absl::InvalidArgumentError(
        f.tls_key.empty()
            ? "--tls-cert needs --tls-key (the certificate's private key)"
            : "--tls-key needs --tls-cert (the key's certificate)");
  }
  if (!f.tls_client_ca.empty() && f.tls_cert.empty()) {
    return absl::InvalidArgumentError(
        "--tls-client-ca needs --tls-cert and --tls-key");
  }
  if (!(f.tokens_reload_every >= 0)) {
    return absl::InvalidArgumentError("--tokens-reload-every must be >= 0");
  }
  if (!(f.raw_max_wait >= 0 && f.raw_max_wait <= 60)) {
    return absl::InvalidArgumentError("--raw-max-wait: want 0..60 seconds");
  }
  if (f.resume_versions < 0 || f.resume_versions > 100) {
    return absl::InvalidArgumentError("--resume-versions: want 0..100");
  }
  if (!(f.raw_max_time_jump > 0 && f.raw_max_time_jump <= 3600)) {
    return absl::InvalidArgumentError(
        "--raw-max-time-jump: want more than 0, at most 3600 seconds");
  }
  if (!(f.http_header_timeout > 0 && f.http_header_timeout <= 3600 &&
        f.http_body_timeout > 0 && f.http_body_timeout <= 3600 &&
        f.http_write_timeout > 0 && f.http_write_timeout <= 3600 &&
        f.http_keepalive_timeout >= 0 && f.http_keepalive_timeout <= 3600)) {
    return absl::InvalidArgumentError(
        "--http-header-timeout, --http-body-timeout and --http-write-timeout: "
        "want more than 0, --http-keepalive-timeout 0 or more; at most 3600 "
        "seconds");
  }
  if (f.http_max_header_bytes < 1024 || f.http_max_header_bytes > 1 << 24) {
    return absl::InvalidArgumentError(
        "--http-max-header-bytes: want 1024..16777216");
  }
  if (f.http_keepalive_max_requests < 1 ||
      f.http_keepalive_max_requests > UINT32_MAX) {
    return absl::InvalidArgumentError(
        "--http-keepalive-max-requests: want 1 or more");
  }
  options->health_address = f.health_address;
  options->http_connection.header_timeout_s = f.http_header_timeout;
  options->http_connection.max_header_bytes =
      static_cast<uint32_t>(f.http_max_header_bytes);
  options->http_connection.body_timeout_s = f.http_body_timeout;
  options->http_connection.write_timeout_s = f.http_write_timeout;
  options->http_connection.keepalive_timeout_s = f.http_keepalive_timeout;
  options->http_connection.keepalive_max_requests =
      static_cast<uint32_t>(f.http_keepalive_max_requests);
  options->grpc_address = f.grpc_address;
  options->http_address = f.http_address;
  options->models = f.models;
  options->model_set = f.model_set;
  options->resume_versions = static_cast<uint32_t>(f.resume_versions);
  options->max_sessions = static_cast<uint32_t>(f.max_sessions);
  options->max_message_bytes = static_cast<uint32_t>(f.max_message_bytes);
  options->limits.max_streams_per_connection =
      static_cast<uint32_t>(f.max_streams_per_connection);
  options->limits.max_streams_per_token =
      static_cast<uint32_t>(f.max_streams_per_token);
  options->limits.max_messages_per_second_per_connection =
      f.max_messages_per_second_per_connection;
  options->limits.max_messages_per_second_per_token =
      f.max_messages_per_second_per_token;
  options->limits.message_burst_seconds = f.message_burst_seconds;
  options->idle_timeout_s = f.idle_timeout;
  options->drain_timeout_s = f.drain_timeout;
  options->drain_tell_timeout_s = f.drain_tell_timeout;
  options->reload_every_s = f.reload_every;
  options->threads = static_cast<uint32_t>(f.threads);
  options->work_threads = static_cast<int>(f.work_threads);
  options->session.max_steps = static_cast<uint32_t>(f.max_steps);
  options->session.max_objects = static_cast<uint32_t>(f.max_objects);
  options->session.max_plan_events = static_cast<uint32_t>(f.max_plan_events);
  options->session.max_batch_samples =
      static_cast<uint32_t>(f.max_batch_samples);
  options->session.verdict.unknown_confidence = f.unknown_confidence;
  options->session.verdict.require_detection = f.require_detection;
  options->session.verdict.engines_detect = f.engines_detect;
  options->session.weighted_consensus = f.weighted_consensus;
  options->session.raw.max_wait_seconds = f.raw_max_wait;
  options->session.raw.max_audio_chunk_bytes =
      static_cast<uint32_t>(f.max_audio_chunk_bytes);
  options->session.raw.max_detections = static_cast<uint32_t>(f.max_detections);
  options->session.raw.max_time_jump_seconds = f.raw_max_time_jump;
  options->keepalive_time_s = f.keepalive_time;
  options->keepalive_timeout_s = f.keepalive_timeout;
  options->keepalive_permit_without_calls = f.keepalive_permit_without_calls;
  options->min_ping_interval_s = f.min_ping_interval;
  options->max_connection_idle_s = f.max_connection_idle;
  options->max_connection_age_s = f.max_connection_age;
  options->max_connection_age_grace_s = f.max_connection_age_grace;
  options->tls_cert = f.tls_cert;
  options->tls_key = f.tls_key;
  options->tls_client_ca = f.tls_client_ca;
  options->tokens_file = f.tokens_file;
  options->tokens_reload_every_s = f.tokens_reload_every;
  options->metrics_address = f.metrics_address;
  options->dashboard_dir = f.dashboard_dir;
  options->dashboard.max_watchers =
      static_cast<uint32_t>(f.dashboard_max_watchers);
  options->dashboard.queue_length = static_cast<uint32_t>(f.dashboard_queue);
  options->dashboard.recent_identifications =
      static_cast<uint32_t>(f.dashboard_recent);
  return StoreOptions(f, options);
}

// Written whole, then renamed into place, so a reader never sees half.
absl::Status WriteReadyFile(const std::string& path, const Server::Ports& p) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    out << absl::StrFormat(
        "{\"grpc_port\":%d,\"http_port\":%d,\"pid\":%d,\"metrics_port\":%d,"
        "\"health_port\":%d}\n",
        p.grpc, p.http, static_cast<int>(getpid()), p.metrics, p.health);
    if (!out.good()) return absl::UnavailableError("cannot write " + tmp);
  }
  std::error_code error;
  std::filesystem::rename(tmp, path, error);
  if (error) {
    return absl::UnavailableError("cannot rename " + tmp + ": " +
                                  error.message());
  }
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  const ServerOptions defaults;
  Flags f{defaults.grpc_address,
          defaults.http_address,
          defaults.models.string(),
          defaults.model_set,
          "",
          defaults.max_sessions,
          defaults.session.max_steps,
          defaults.session.max_objects,
          defaults.session.max_plan_events,
          defaults.session.max_batch_samples,
          defaults.max_message_bytes,
          defaults.limits.max_streams_per_connection,
          defaults.limits.max_streams_per_token,
          defaults.limits.max_messages_per_second_per_connection,
          defaults.limits.max_messages_per_second_per_token,
          defaults.limits.message_burst_seconds,
          defaults.idle_timeout_s,
          defaults.drain_timeout_s,
          defaults.drain_tell_timeout_s,
          defaults.reload_every_s,
          defaults.session.verdict.unknown_confidence,
          defaults.threads,
          defaults.work_threads,
          defaults.session.verdict.require_detection,
          defaults.session.weighted_consensus,
          defaults.session.verdict.engines_detect,
          DefaultDashboardDir(),
          defaults.dashboard.max_watchers,
          defaults.dashboard.queue_length,
          defaults.dashboard.recent_identifications,
          defaults.session.raw.max_wait_seconds,
          defaults.session.raw.max_audio_chunk_bytes,
          defaults.session.raw.max_detections,
          defaults.session.raw.max_time_jump_seconds,
          defaults.keepalive_time_s,
          defaults.keepalive_timeout_s,
          defaults.keepalive_permit_without_calls,
          defaults.min_ping_interval_s,
          defaults.max_connection_idle_s,
          defaults.max_connection_age_s,
          defaults.max_connection_age_grace_s,
          defaults.tls_cert.string(),
          defaults.tls_key.string(),
          defaults.tls_client_ca.string(),
          defaults.tokens_file.string(),
          defaults.tokens_reload_every_s,
          defaults.metrics_address,
          defaults.resume_versions,
          "state",
          "",
          false,
          defaults.store.queue_episodes,
          static_cast<int64_t>(defaults.store.queue_bytes),
          defaults.store.retention_days,
          static_cast<int64_t>(defaults.recording.max_episode_bytes),
          defaults.store_flush_timeout_s,
          defaults.health_address,
          defaults.http_connection.header_timeout_s,
          defaults.http_connection.max_header_bytes,
          defaults.http_connection.body_timeout_s,
          defaults.http_connection.write_timeout_s,
          defaults.http_connection.keepalive_timeout_s,
          defaults.http_connection.keepalive_max_requests,
          defaults.adapt_online,
          defaults.adapt_queue,
          defaults.store.summary_max_buckets,
          defaults.store.summary_max_rows};
  TextFlags text = DefaultTextFlags(defaults.session);
  wentwrong::FlagSet flags("wentwrongd [--flag value]...");
  Register(flags, f);
  RegisterText(flags, text);
  ServerOptions options;
  absl::Status status =
      flags.Parse(std::vector<std::string>(argv + 1, argv + argc));
  if (status.ok() && flags.help_requested()) {
    std::cout << flags.Usage();
    return 0;
  }
  if (status.ok()) status = ToOptions(f, &options);
  if (status.ok()) status = ToTextOptions(text, &options.session);
  if (!status.ok()) {
    std::cerr << "wentwrongd: " << status.message() << "\n" << flags.Usage();
    return 2;
  }

  // Signals go to the sigwait below only: block them before any thread
  // starts, so every thread inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  signal(SIGPIPE, SIG_IGN);

  Server server(options);
  absl::StatusOr<Server::Ports> ports = server.Start();
  if (!ports.ok()) {
    std::cerr << "wentwrongd: " << ports.status().message() << "\n";
    // A file the flags name that cannot be used is a usage error (2); an
    // address that cannot be bound is not (1).
    return absl::IsInvalidArgument(ports.status()) ||
                   absl::IsNotFound(ports.status())
               ? 2
               : 1;
  }
  if (!f.ready_file.empty()) {
    if (absl::Status s = WriteReadyFile(f.ready_file, *ports); !s.ok()) {
      std::cerr << "wentwrongd: " << s.message() << " (--ready-file)\n";
      return 1;
    }
  }
  for (;;) {
    int signal_number = 0;
    if (sigwait(&signals, &signal_number) != 0) continue;
    if (signal_number == SIGHUP) {
      std::cerr << "wentwrongd: SIGHUP: reloading the model sets\n";
      (void)server.Reload();
      continue;
    }
    std::cerr << "wentwrongd: " << strsignal(signal_number) << ": draining\n";
    break;
  }
  server.Drain();
  if (!f.ready_file.empty()) std::remove(f.ready_file.c_str());
  return 0;
}
