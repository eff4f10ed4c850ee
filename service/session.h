// One episode's session: everything the service keeps about a stream, and
// nothing it shares with other sessions but the immutable model set. It
// knows protobuf messages, not gRPC: the stream reactor, Identify and the
// HTTP endpoint all drive the same Session, so their answers agree.
//
// Per accepted observation the session validates it, encodes it, appends
// the features to the history, steps the detector and every engine (O(1)
// per step each) and answers a StepResult. At the first detection (unless
// identify_at_end_only) and at End it labels the whole history with every
// engine, votes, finds the onset, collects evidence and answers an
// Identification.
//
// Raw sensor samples (EpisodeRequest.raw) go to a fusion::RawFusion made at
// the first one; every observation it fuses gets the plan's action as of
// its own time and is stepped like a fused observation (docs/service.md,
// "Raw samples").
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "engine/detect/expectations.h"
#include "engine/evidence/evidence.h"
#include "engine/fusion/raw_fusion.h"
#include "engine/identify/verdict.h"
#include "service/serving_models.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::service {

// The largest answer (one EpisodeResponse, or an IdentifyResponse) the
// server makes: gRPC's default receive limit for a client (4 MiB). A
// session whose worst-case Identification could be larger is refused at
// Start; an Identify whose answer would be larger is refused.
inline constexpr size_t kMaxAnswerBytes = 4 << 20;
// Upper ends of --max-id-bytes and --max-note-bytes: with them, the worst
// Identification of a session still fits kMaxAnswerBytes (the bound is
// checked at Start, session_identify.h, IdentificationBound).
inline constexpr uint32_t kMaxIdBytesLimit = 16 << 10;
inline constexpr uint32_t kMaxNoteBytesLimit = 16 << 10;
// Longest episode id (start.episode_id): it is echoed in every
// SessionInfo and the dashboard's lists.
inline constexpr size_t kMaxEpisodeIdBytes = 256;
// Longest name of something the server serves that a client asks for:
// start.model_set, start.engines[i], start.options.resume.model_version.
// They are folder, engine and version names of this server's making,
// never this long; a longer one cannot match and is refused unread.
inline constexpr size_t kMaxServedNameBytes = 256;
// Most engines a Start may name (start.engines); a model set has a handful.
inline constexpr int kMaxStartEngines = 64;

// Limits and thresholds; each is a wentwrongd flag (docs/service.md).
struct SessionOptions {
  // Most observations in one episode (--max-steps): 100,000 steps are
  // 2 h 47 min at 10 Hz. Further observations are refused with
  // RESOURCE_EXHAUSTED; the session goes on (End still identifies).
  uint32_t max_steps = 100'000;
  // Most objects in one observation (--max-objects).
  uint32_t max_objects = 64;
  // Most plan events in one episode (--max-plan-events).
  uint32_t max_plan_events = 100'000;
  // Longest name a client sends (--max-id-bytes): object ids, types and
  // `on`, action targets and supports (observations and plan events), raw
  // detection ids and types, generic value names and categorical values.
  // Names are identifiers ("milk_bottle", a UUID, a ROS frame path); 128
  // bytes hold any of them. Longer is refused with INVALID_ARGUMENT naming
  // the field. At most kMaxIdBytesLimit, so that an answer stays under
  // kMaxAnswerBytes.
  uint32_t max_id_bytes = 128;
  // Longest plan-event note (--max-note-bytes): free text echoed into the
  // detection's reason and evidence. At most kMaxNoteBytesLimit.
  uint32_t max_note_bytes = 1024;
  // Most distinct object ids one episode names in its observations
  // (--max-episode-objects): the encoder, the expectation rules and the
  // evidence follow each object seen, so the session's memory grows with
  // them. An observation that would pass the limit is refused with
  // RESOURCE_EXHAUSTED (field observation.manipulation.objects[i].id).
  uint32_t max_episode_objects = 256;
  // Bytes of client strings a session keeps (--max-session-text-bytes):
  // the targets and supports of every distinct action state it records
  // (for the onset's action and the evidence) and the plan events waiting
  // for raw ticks, notes included. Counted as they are taken in and never
  // given back, so an upper bound of what is kept. A request that would
  // pass it is refused with RESOURCE_EXHAUSTED; the session goes on. An
  // episode of 100,000 plan events naming 20-byte objects takes 4 MB.
  uint64_t max_session_text_bytes = 8 << 20;
  // Most raw samples in one RawBatch request (--max-batch-samples): 256
  // hold a second of 16 kHz audio in 64 ms chunks with gripper, laser and
  // camera at their rates several times over. A larger batch is refused
  // whole with RESOURCE_EXHAUSTED; the session goes on.
  uint32_t max_batch_samples = 256;
  // How the engines' verdicts and the detection make the episode's answer
  // (engine/identify/verdict.h): the vote, --unknown-confidence (0.5),
  // --require-detection (true), the consensus rule (the majority).
  VerdictOptions verdict;
  detect::ExpectationOptions expectations;
  evidence::EvidenceOptions evidence;
  // Each engine's verdict weighed by the model set's consensus weights
  // (wentwrong train --tune stores them; a set without any: the plain
  // majority) (--weighted-consensus; false: always the plain majority).
  bool weighted_consensus = true;
  // The fusion of raw samples: --raw-max-wait, --max-audio-chunk-bytes,
  // --max-detections, --raw-max-time-jump (engine/fusion/raw_fusion.h).
  fusion::RawFusionOptions raw;
};

// What a session's raw fusion did since it last reported: RawFusion's
// counters, and the fused ticks the session dropped because they were not
// after the previous step (a fused observation came first).
struct RawCounts {
  fusion::RawFusionStats fusion;
  uint64_t dropped_ticks = 0;
};

// Where the session reports what it did, for metrics. Called on the
// session's thread; implementations must be thread-safe across sessions.
class SessionObserver {
 public:
  virtual ~SessionObserver() = default;
  // An observation was accepted and stepped; seconds[i] is the time engine
  // i of SessionInfo.engines took for it.
  virtual void OnStep(const std::vector<std::string>& engines,
                      const std::vector<double>& seconds) = 0;
  // A request was refused with a RequestError of `code` (a grpc code).
  virtual void OnRefused(int code) = 0;
  // The first detection of the episode.
  virtual void OnDetection(const v1::Detection& detection) = 0;
  // An Identification was made; seconds[i] is engine i's labelling time.
  virtual void OnIdentification(const v1::Identification& identification,
                                const std::vector<double>& seconds) = 0;
  // The raw fusion's counters since the previous call (deltas, never all
  // zero): after a raw request that closed ticks, at End and when the
  // session is destroyed. Refused raw samples are also reported to
  // OnRefused, at once.
  virtual void OnRawCounts(const RawCounts& delta) { (void)delta; }

  // Live watching (the dashboard). A session asks once, when it is
  // created, for the flag that says whether anyone watches it (null: never
  // watched), and calls OnWatchedStep only while the flag is set: one
  // relaxed atomic load per step when nobody watches. The flag must stay
  // valid until OnSessionClosed.
  virtual const std::atomic<bool>* WatchFlag(const v1::SessionInfo& info) {
    (void)info;
    return nullptr;
  }
  // An accepted step of a watched session: the observation as stepped
  // (fused on the server for raw samples) and its answer.
  virtual void OnWatchedStep(const v1::SessionInfo& info,
                             const v1::Observation& observation,
                             const v1::StepResult& step) {
    (void)info, (void)observation, (void)step;
  }
  // An Identification of a session (a session's own, with its info).
  virtual void OnSessionIdentification(const v1::SessionInfo& info,
                                       const v1::Identification& id) {
    (void)info, (void)id;
  }
  // The session is being destroyed; its watch flag is no longer read.
  virtual void OnSessionClosed(const v1::SessionInfo& info) { (void)info; }
};

// The checks of a Start that need no model set, made before one is looked
// up: an episode_id present and at most kMaxEpisodeIdBytes, model_set,
// resume.model_version and each engine name at most kMaxServedNameBytes,
// at most kMaxStartEngines engines (InvalidArgument naming the field and
// quoting a bounded prefix), and `options` in range (InvalidArgument naming
// the flag).
[[nodiscard]] absl::Status CheckStartRequest(const v1::Start& start,
                                             const SessionOptions& options);

class Session {
 public:
  // Starts a session for `start` on `models` (which it keeps alive).
  // CheckStartRequest's errors, NotFound for an engine the set does not
  // have (naming the engines it has), InvalidArgument for an engine named
  // twice, FailedPrecondition when the session's worst Identification
  // (IdentificationBound) could pass kMaxAnswerBytes. `observer` may be null
  // and must outlive the session.
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<Session>> Create(
      const v1::Start& start, std::shared_ptr<const ServingModelSet> models,
      const SessionOptions& options, SessionObserver* observer = nullptr);

  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;
  ~Session();

  const v1::SessionInfo& info() const;

  // Handles one request after Start and appends its answers to `out`, each
  // with request.seq: a StepResult (then an Identification if the detector
  // first fired), an Identification at End, or a RequestError for a
  // request refused (a second Start, a request after End, an observation
  // that does not validate: wrong kind, NaN or infinite values, time not
  // after the previous step's, too many objects or steps; a plan event of
  // an unknown kind; a raw sample RawFusion refuses, with its code and
  // field; a name or note over its limit; an observation naming more than
  // max_episode_objects objects in the episode, or a request whose strings
  // would pass max_session_text_bytes, RESOURCE_EXHAUSTED). A refused
  // request changes nothing.
  //
  // A raw sample answers the StepResults of the ticks it closed (with its
  // seq); a raw batch answers exactly what its samples would one by one,
  // all with the batch's seq, a refused sample's RequestError field
  // prefixed "raw_batch.samples[i]." (more than max_batch_samples samples:
  // one RESOURCE_EXHAUSTED refusal, nothing taken); End first flushes the open
  // ticks (answered with End's seq). A plan event applies to the ticks at or
  // after its t: while raw ticks are open, one after the oldest open tick waits
  // (at most max_plan_events) until the ticks before it have been stepped.
  // Fused observations and raw ticks may be mixed; a tick not after the last
  // step is dropped (counted in RawCounts.dropped_ticks, not answered).
  void Handle(const v1::EpisodeRequest& request,
              std::vector<v1::EpisodeResponse>* out);

  bool ended() const;
  uint32_t steps() const;  // observations accepted so far

  // Deferred identification, for a caller that makes it on another thread
  // (the stream reactor's work pool) so that its own thread answers other
  // streams meanwhile. With `defer` set, Handle of an observation (not of
  // raw samples, whose ticks step after it) that first detects answers its
  // StepResult and leaves out the Identification (TRIGGER_DETECTION) that
  // would follow it; identification_deferred() is then true, and
  // TakeDeferred appends that Identification (the observation's seq) made
  // from the same history, so that the answers are exactly those of a
  // session that does not defer. Handle takes a deferred one first itself,
  // so that nothing is lost or reordered. Default: not deferred.
  void set_defer_identification(bool defer);
  bool identification_deferred() const;
  void TakeDeferred(std::vector<v1::EpisodeResponse>* out);

 private:
  struct State;
  explicit Session(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

// The stream that IdentifyRequest stands for: Start (seq 1), then the
// observations, raw samples and plan events merged by time (at equal times
// a plan event first, then an observation, then a raw sample; each list
// keeps its own order), seq 2, 3, ..., then End.
std::vector<v1::EpisodeRequest> ExpandIdentifyRequest(
    const v1::IdentifyRequest& request);

// Runs a whole IdentifyRequest through a Session. Errors as Session::Create;
// refused requests are listed in the response's errors. RESOURCE_EXHAUSTED
// when the response would pass kMaxAnswerBytes (steps with include_steps,
// refused requests), saying which; the episode is not run further.
[[nodiscard]] absl::StatusOr<v1::IdentifyResponse> RunIdentify(
    const v1::IdentifyRequest& request,
    std::shared_ptr<const ServingModelSet> models,
    const SessionOptions& options, SessionObserver* observer = nullptr);

}  // namespace wentwrong::service
