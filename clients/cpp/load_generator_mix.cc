#include "clients/cpp/load_generator_mix.h"

#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "clients/cpp/episode_requests.h"

namespace wentwrong::client {
namespace {

using Request = v1::EpisodeRequest;
using Response = v1::EpisodeResponse;
constexpr size_t kMaxExamples = 5;
// Observations the client that does not read sends at most: far more
// answers than the flow-control windows and the server's queue hold.
constexpr int kNoReadObservations = 3000;

enum class Kind {
  kBeforeStart,
  kSeqBack,
  kNan,
  kUnknownEngine,
  kOversize,
  kNoRead,
  kMaxStrings
};
constexpr Kind kKinds[] = {Kind::kBeforeStart,   Kind::kSeqBack,  Kind::kNan,
                           Kind::kUnknownEngine, Kind::kOversize, Kind::kNoRead,
                           Kind::kMaxStrings};

// What came back on one stream.
struct Exchange {
  std::vector<Response> answers;
  grpc::Status status;
};

std::string Describe(const grpc::Status& status) {
  return absl::StrCat("status ", status.error_code(), " \"",
                      status.error_message(), "\"");
}

const Response* FindError(const Exchange& e) {
  for (const Response& r : e.answers) {
    if (r.has_error()) return &r;
  }
  return nullptr;
}

int CountErrors(const Exchange& e) {
  int n = 0;
  for (const Response& r : e.answers) n += r.has_error();
  return n;
}

bool EndedIdentified(const Exchange& e) {
  if (!e.status.ok() || e.answers.empty()) return false;
  const Response& last = e.answers.back();
  return last.has_identification() &&
         last.identification().trigger() == v1::Identification::TRIGGER_END;
}

// The first `n` observation requests of `requests` (EpisodeRequests).
std::vector<Request> Observations(const std::vector<Request>& requests,
                                  size_t n) {
  std::vector<Request> out;
  for (const Request& r : requests) {
    if (out.size() == n) break;
    if (r.has_observation()) out.push_back(r);
  }
  return out;
}

Request WithSeq(Request r, uint64_t seq) {
  r.set_seq(seq);
  return r;
}

Request EndRequest(uint64_t seq) {
  Request end;
  end.set_seq(seq);
  end.mutable_end();
  return end;
}

// `s` made exactly `n` bytes long: cut, or padded with its own bytes
// ("x" for an empty one), so that distinct names stay distinct.
std::string Pad(const std::string& s, size_t n) {
  std::string out = s.empty() ? std::string("x") : s;
  out.push_back('~');
  while (out.size() < n) out.append(out.substr(0, n - out.size()));
  out.resize(n);
  return out;
}

// The episode with every string a client sends at its limit (names at
// max_id_bytes, notes at max_note_bytes, the episode id at 256 bytes),
// then one observation whose first object id is a byte over, then End.
std::vector<Request> MaximalStrings(std::vector<Request> all,
                                    const MixOptions& options) {
  const size_t id = static_cast<size_t>(options.max_id_bytes);
  const auto pad_action = [id](v1::ActionState* a) {
    a->set_target(Pad(a->target(), id));
    a->set_support(Pad(a->support(), id));
  };
  Request* last = nullptr;
  for (Request& r : all) {
    if (r.has_start()) {
      r.mutable_start()->set_episode_id(Pad(r.start().episode_id(), 256));
    } else if (r.has_plan()) {
      pad_action(r.mutable_plan()->mutable_action());
      r.mutable_plan()->set_note(
          Pad(r.plan().note(), static_cast<size_t>(options.max_note_bytes)));
    } else if (r.has_observation() && r.observation().has_manipulation()) {
      v1::ManipulationObservation* m =
          r.mutable_observation()->mutable_manipulation();
      pad_action(m->mutable_action());
      for (v1::ObjectBelief& o : *m->mutable_objects()) {
        o.set_id(Pad(o.id(), id));
        o.set_type(Pad(o.type(), id));
        o.set_on(Pad(o.on(), id));
      }
      last = &r;
    }
  }
  if (last == nullptr || all.size() < 2 ||
      last->observation().manipulation().objects_size() == 0) {
    return {};
  }
  // One over the limit, at a time after the last step: refused, naming
  // the field; the episode goes on to End.
  Request over = *last;
  v1::Observation* o = over.mutable_observation();
  o->set_t(o->t() + 1);
  o->mutable_manipulation()->mutable_objects(0)->set_id(Pad("over", id + 1));
  Request end = all.back();
  all.pop_back();
  over.set_seq(end.seq());
  end.set_seq(end.seq() + 1);
  all.push_back(std::move(over));
  all.push_back(std::move(end));
  return all;
}

// The one RequestError of `e`, whose episode then went on to End; null
// (and `wrong` says what came instead) otherwise.
const v1::RequestError* OneErrorThenEnd(const Exchange& e, std::string* wrong) {
  const Response* error = FindError(e);
  if (error == nullptr || CountErrors(e) != 1) {
    *wrong = absl::StrCat(CountErrors(e), " request errors, want 1; ",
                          Describe(e.status));
    return nullptr;
  }
  if (!EndedIdentified(e)) {
    *wrong =
        absl::StrCat("the episode did not go on to End: ", Describe(e.status));
    return nullptr;
  }
  return &error->error();
}

// Why `e` is not what `kind` should get; empty when it is.
std::string Check(Kind kind, const Exchange& e) {
  const grpc::StatusCode code = e.status.error_code();
  const std::string& message = e.status.error_message();
  switch (kind) {
    case Kind::kBeforeStart:
      if (code == grpc::StatusCode::FAILED_PRECONDITION &&
          absl::StrContains(message, "must be Start")) {
        return "";
      }
      return Describe(e.status);
    case Kind::kSeqBack:
    case Kind::kNan: {
      std::string wrong;
      const v1::RequestError* error = OneErrorThenEnd(e, &wrong);
      if (error == nullptr) return wrong;
      const v1::RequestError& r = *error;
      const bool right =
          kind == Kind::kSeqBack
              ? r.code() == 3 && r.field() == "observation.t" &&
                    absl::StrContains(r.message(), "is not after")
              : r.code() == 3 && absl::StrContains(r.message(),
                                                   "must be "
                                                   "finite");
      if (!right) {
        return absl::StrCat("request error code ", r.code(), " field ",
                            r.field(), ": ", r.message());
      }
      return "";
    }
    case Kind::kUnknownEngine:
      if (code == grpc::StatusCode::NOT_FOUND &&
          absl::StrContains(message, "no-such-engine")) {
        return "";
      }
      return Describe(e.status);
    case Kind::kOversize:
      if (code == grpc::StatusCode::RESOURCE_EXHAUSTED) return "";
      return Describe(e.status);
    case Kind::kNoRead:
      // Either its answers fit the flow-control windows and the episode
      // ended, or the server, blocked writing, ended it.
      if (EndedIdentified(e) ||
          (code == grpc::StatusCode::DEADLINE_EXCEEDED &&
           absl::StrContains(message, "--idle-timeout"))) {
        return "";
      }
      return Describe(e.status);
    case Kind::kMaxStrings: {
      // Everything at its limit is taken; the one over is refused naming
      // its field, with a message that does not echo it whole.
      std::string wrong;
      const v1::RequestError* error = OneErrorThenEnd(e, &wrong);
      if (error == nullptr) return wrong;
      const v1::RequestError& r = *error;
      if (r.code() != 3 ||
          r.field() != "observation.manipulation.objects[0].id" ||
          !absl::StrContains(r.message(), "--max-id-bytes") ||
          r.message().size() > 400) {
        return absl::StrCat("request error code ", r.code(), " field ",
                            r.field(), ": ", r.message().substr(0, 200));
      }
      return "";
    }
  }
  return "unknown misbehaviour";
}

}  // namespace

const std::vector<std::string>& Misbehaviours() {
  static const std::vector<std::string>* const kNames =
      new std::vector<std::string>{
          "observation_before_start", "seq_back",         "nan_value",
          "unknown_engine",           "oversize_message", "not_reading",
          "maximal_strings"};
  return *kNames;
}

uint64_t MixReport::misbehaved_total() const {
  uint64_t n = 0;
  for (const auto& [name, count] : misbehaved) n += count;
  return n;
}

void MixReport::Merge(const MixReport& other) {
  idle_streams += other.idle_streams;
  idle_told_why += other.idle_told_why;
  for (const auto& [name, count] : other.misbehaved) misbehaved[name] += count;
  unexpected += other.unexpected;
  for (const std::string& e : other.unexpected_examples) {
    if (unexpected_examples.size() < kMaxExamples) {
      unexpected_examples.push_back(e);
    }
  }
}

MixClients::MixClients(std::string target, const std::vector<Episode>* episodes,
                       MixOptions options)
    : target_(std::move(target)),
      episodes_(episodes),
      options_(std::move(options)) {
  stub_ = v1::AnomalyService::NewStub(NewChannel());
  for (Kind kind : kKinds) {
    report_.misbehaved[Misbehaviours()[static_cast<size_t>(kind)]] = 0;
  }
}

MixClients::~MixClients() { Stop(); }

std::shared_ptr<grpc::Channel> MixClients::NewChannel() const {
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  // Room for the oversize request, which the server is to refuse.
  const int max_bytes = options_.server_max_message_bytes + (1 << 20);
  // TLS and the token as the robots' channels, whose making checked the
  // files; should they have gone since, the plaintext channel's calls fail
  // and are counted as such.
  absl::StatusOr<std::shared_ptr<grpc::Channel>> made =
      MakeChannel(target_, options_.security, max_bytes, args);
  if (made.ok()) return *std::move(made);
  args.SetMaxReceiveMessageSize(max_bytes);
  args.SetMaxSendMessageSize(max_bytes);
  return grpc::CreateCustomChannel(target_, grpc::InsecureChannelCredentials(),
                                   args);
}

void MixClients::Start() {
  if (!threads_.empty() || episodes_->empty()) return;
  for (int i = 0; i < options_.idle_clients; ++i) {
    threads_.emplace_back([this, i] { Idle(i); });
  }
  for (int i = 0; i < options_.misbehaving_clients; ++i) {
    threads_.emplace_back([this, i] { Misbehave(i); });
  }
}

void MixClients::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_.store(true);
    for (grpc::ClientContext* context : live_) context->TryCancel();
  }
  wake_.notify_all();
  for (std::thread& t : threads_) t.join();
  threads_.clear();
}

MixReport MixClients::report() const {
  std::lock_guard<std::mutex> lock(mu_);
  return report_;
}

bool MixClients::Register(grpc::ClientContext* context) {
  std::lock_guard<std::mutex> lock(mu_);
  if (stop_.load()) return false;
  live_.insert(context);
  return true;
}

void MixClients::Unregister(grpc::ClientContext* context) {
  std::lock_guard<std::mutex> lock(mu_);
  live_.erase(context);
}

void MixClients::Count(const std::string& client, bool expected,
                       const std::string& what) {
  std::lock_guard<std::mutex> lock(mu_);
  if (stop_.load()) return;  // cut by Stop: not counted
  if (expected) return;
  ++report_.unexpected;
  if (report_.unexpected_examples.size() < kMaxExamples) {
    report_.unexpected_examples.push_back(absl::StrCat(client, ": ", what));
  }
}

void MixClients::SleepFor(double seconds) {
  std::unique_lock<std::mutex> lock(mu_);
  wake_.wait_for(lock, std::chrono::duration<double>(seconds),
                 [this] { return stop_.load(); });
}

namespace {

// One stream: writes `requests` (stopping at the first that fails), closes
// the write side, calls `hold` (which reads nothing) when it is set, then
// reads every answer and returns them with the status. `context` is set up
// by the caller.
Exchange Run(v1::AnomalyService::Stub* stub, grpc::ClientContext* context,
             const std::vector<Request>& requests,
             const std::function<void()>& hold) {
  Exchange e;
  std::unique_ptr<grpc::ClientReaderWriter<Request, Response>> stream =
      stub->StreamEpisode(context);
  for (const Request& r : requests) {
    if (!stream->Write(r)) break;
  }
  stream->WritesDone();
  if (hold) hold();
  Response response;
  while (stream->Read(&response)) e.answers.push_back(std::move(response));
  e.status = stream->Finish();
  return e;
}

void SetDeadline(grpc::ClientContext* context, double seconds) {
  context->set_deadline(
      std::chrono::system_clock::now() +
      std::chrono::duration_cast<std::chrono::system_clock::duration>(
          std::chrono::duration<double>(seconds)));
}

}  // namespace

void MixClients::Idle(int index) {
  for (uint64_t n = 0; !stop_.load(); ++n) {
    const std::string name = absl::StrCat("idle", index, "-", n);
    EpisodeRequestOptions o;
    o.episode_id = name;
    o.model_set = options_.model_set;
    o.engines = options_.engines;
    const Episode& episode = (*episodes_)[(index + n) % episodes_->size()];
    // Every other stream sends Start; the others send nothing at all.
    std::vector<Request> start;
    if ((index + n) % 2 == 0) start.push_back(EpisodeRequests(episode, o)[0]);
    grpc::ClientContext context;
    SetDeadline(&context, options_.give_up_seconds);
    if (!Register(&context)) return;
    // Writes what it has, then waits, without closing its side.
    std::unique_ptr<grpc::ClientReaderWriter<Request, Response>> stream =
        stub_->StreamEpisode(&context);
    for (const Request& r : start) stream->Write(r);
    Response response;
    while (stream->Read(&response)) {
    }
    const grpc::Status status = stream->Finish();
    Unregister(&context);
    const bool told =
        status.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED &&
        absl::StrContains(status.error_message(), "--idle-timeout");
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (stop_.load()) return;
      ++report_.idle_streams;
      if (told) ++report_.idle_told_why;
    }
    Count(name, told,
          absl::StrCat("idle stream ended with ", Describe(status),
                       ", want DEADLINE_EXCEEDED naming "
                       "--idle-timeout"));
  }
}

void MixClients::Misbehave(int index) {
  const size_t kinds = std::size(kKinds);
  for (uint64_t n = 0; !stop_.load(); ++n) {
    const Kind kind = kKinds[(index + n) % kinds];
    const std::string& what = Misbehaviours()[static_cast<size_t>(kind)];
    const std::string name =
        absl::StrCat("misbehave", index, "-", n, "-", what);
    EpisodeRequestOptions o;
    o.episode_id = name;
    o.model_set = options_.model_set;
    o.engines = options_.engines;
    const Episode& episode = (*episodes_)[(index + n) % episodes_->size()];
    const std::vector<Request> all = EpisodeRequests(episode, o);
    const std::vector<Request> obs = Observations(all, 3);
    std::vector<Request> requests;
    bool hold = false;
    switch (kind) {
      case Kind::kBeforeStart:
        if (!obs.empty()) requests.push_back(WithSeq(obs[0], 1));
        break;
      case Kind::kSeqBack:
        if (obs.size() < 3) break;
        requests = {all[0],       obs[0], obs[1], obs[0], WithSeq(obs[2], 4),
                    EndRequest(5)};
        break;
      case Kind::kNan: {
        if (obs.size() < 2) break;
        Request bad = obs[1];
        if (bad.observation().has_manipulation()) {
          bad.mutable_observation()->mutable_manipulation()->set_gripper_force(
              std::numeric_limits<float>::quiet_NaN());
        } else {
          bad.mutable_observation()->set_t(
              std::numeric_limits<double>::quiet_NaN());
        }
        requests = {all[0], obs[0], bad, WithSeq(obs[1], 4), EndRequest(5)};
        break;
      }
      case Kind::kUnknownEngine: {
        Request start = all[0];
        start.mutable_start()->clear_engines();
        start.mutable_start()->add_engines("no-such-engine");
        requests = {start, EndRequest(2)};
        break;
      }
      case Kind::kOversize: {
        Request plan;
        plan.set_seq(2);
        plan.mutable_plan()->set_kind(v1::PlanEvent::KIND_ACTION_END);
        plan.mutable_plan()->set_note(
            std::string(options_.server_max_message_bytes + (64 << 10), 'x'));
        requests = {all[0], plan, EndRequest(3)};
        break;
      }
      case Kind::kMaxStrings:
        requests = MaximalStrings(all, options_);
        break;
      case Kind::kNoRead: {
        hold = true;
        // The episode again and again, each pass later in time.
        requests.push_back(all[0]);
        const double span =
            obs.empty() ? 1 : all[all.size() - 2].observation().t() + 1;
        uint64_t seq = 2;
        for (int pass = 0; requests.size() < kNoReadObservations; ++pass) {
          for (const Request& r : all) {
            if (!r.has_observation()) continue;
            if (requests.size() >= kNoReadObservations) break;
            Request later = WithSeq(r, seq++);
            later.mutable_observation()->set_t(r.observation().t() +
                                               pass * span);
            requests.push_back(std::move(later));
          }
        }
        break;
      }
    }
    if (requests.empty()) {
      Count(name, false, "the episode is too short to misbehave with");
    } else {
      grpc::ClientContext context;
      SetDeadline(&context, options_.give_up_seconds);
      if (!Register(&context)) return;
      // The oversize request and the client that does not read get a
      // connection of their own, so that whatever they do to a
      // connection (a 4 MiB message in flight, answers piling up unread)
      // touches no other stream.
      std::unique_ptr<v1::AnomalyService::Stub> own;
      if (kind == Kind::kOversize || kind == Kind::kNoRead) {
        own = v1::AnomalyService::NewStub(NewChannel());
      }
      const Exchange e =
          Run(own != nullptr ? own.get() : stub_.get(), &context, requests,
              hold ? std::function<void()>(
                         [this] { SleepFor(options_.not_reading_seconds); })
                   : std::function<void()>());
      Unregister(&context);
      const std::string wrong = Check(kind, e);
      if (wrong.empty()) {
        std::lock_guard<std::mutex> lock(mu_);
        if (!stop_.load()) ++report_.misbehaved[what];
      }
      Count(name, wrong.empty(), wrong);
    }
    SleepFor(options_.misbehave_pause_seconds);
  }
}

}  // namespace wentwrong::client
