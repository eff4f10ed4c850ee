// The transport's limit for StreamEpisode: a gRPC callback server of the
// same AnomalyService method, registered raw as wentwrongd registers it
// (ByteBuffer in and out, each request parsed as an EpisodeRequest), that
// keeps no session. Start is answered with a SessionInfo, every observation
// with a fixed StepResult of the size wentwrongd answers (one EngineStep
// per --engines name with --classes probabilities, the detector's score,
// the detected flag; seq, step and t the request's), End and the half-close
// with a small Identification, and the stream then ends OK. Answers are
// written one at a time in order, reading paused while more than 8 wait, as
// wentwrongd's reactor does. scripts/bench_serving.sh drives it and
// wentwrongd with the same `wentwrong load` and prints the ratios.
//
//   stream_echo_server --address 127.0.0.1:0 --port-file PATH
#include <pthread.h>

#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <fstream>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/strings/str_split.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/impl/codegen/proto_utils.h"
#include "wentwrong/v1/service.grpc.pb.h"

namespace {

using wentwrong::v1::EpisodeRequest;
using wentwrong::v1::EpisodeResponse;

struct EchoOptions {
  std::string address = "127.0.0.1:0";
  std::string port_file;
  // The shipped models/default: five engines, four classes.
  std::vector<std::string> engines = {"lstm", "hmm", "crf-lbfgs", "crf-arow",
                                      "forest"};
  int classes = 4;
};

// The answers every stream shares the shape of.
struct Templates {
  EpisodeResponse info;
  EpisodeResponse step;
  EpisodeResponse end;
};

Templates MakeTemplates(const EchoOptions& o) {
  Templates t;
  wentwrong::v1::SessionInfo* info = t.info.mutable_session();
  info->set_model_set("default");
  info->set_model_version("echo");
  for (int c = 0; c < o.classes; ++c)
    info->add_classes("class" + std::to_string(c));
  for (const std::string& e : o.engines) info->add_engines(e);
  info->set_nominal_detector(true);
  info->set_max_steps(100'000);
  wentwrong::v1::StepResult* step = t.step.mutable_step();
  for (const std::string& e : o.engines) {
    wentwrong::v1::EngineStep* engine = step->add_engines();
    engine->set_engine(e);
    // Not zero, not round: as many bytes as a trained engine's floats.
    for (int c = 0; c < o.classes; ++c) engine->add_probabilities(0.1234f + c);
  }
  step->set_detector_score(-1.2345);
  step->set_detected(false);
  wentwrong::v1::Identification* id = t.end.mutable_identification();
  id->set_trigger(wentwrong::v1::Identification::TRIGGER_END);
  id->set_cause("class0");
  return t;
}

class EchoReactor final
    : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  static constexpr size_t kMaxQueued = 8;

  explicit EchoReactor(const Templates* templates) : templates_(templates) {
    std::lock_guard<std::mutex> lock(mu_);
    StartRead(&read_);
  }

  void OnReadDone(bool ok) override {
    EpisodeResponse answer;
    bool end = !ok, bad = false;
    if (ok) {
      const grpc::Status parsed =
          grpc::SerializationTraits<EpisodeRequest>::Deserialize(&read_,
                                                                 &request_);
      read_.Clear();
      if (!parsed.ok()) {
        bad = true;
      } else if (request_.has_start()) {
        answer = templates_->info;
      } else if (request_.has_observation()) {
        answer = templates_->step;
        answer.mutable_step()->set_step(steps_++);
        answer.mutable_step()->set_t(request_.observation().t());
      } else if (request_.has_end()) {
        answer = templates_->end;
        end = true;
      }
      answer.set_seq(request_.seq());
    } else {
      answer = templates_->end;
    }
    grpc::ByteBuffer bytes;
    bool own = false;
    const bool any =
        ok ? answer.kind_case() != EpisodeResponse::KIND_NOT_SET : steps_ > 0;
    if (any) {
      (void)grpc::SerializationTraits<EpisodeResponse>::Serialize(answer,
                                                                  &bytes, &own);
    }
    std::unique_lock<std::mutex> lock(mu_);
    reading_ = false;
    if (finish_) {
      // Ending already (cancelled): nothing more is queued.
    } else if (bad) {
      finish_ = true;
      dropping_ = true;
      status_ = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "malformed");
    } else {
      if (any) queue_.emplace_back().Swap(&bytes);
      if (end) finish_ = true;
    }
    Pump(lock);
  }

  void OnWriteDone(bool ok) override {
    std::unique_lock<std::mutex> lock(mu_);
    writing_ = false;
    if (!queue_.empty()) queue_.pop_front();
    if (!ok) {
      finish_ = true;
      dropping_ = true;
      status_ = grpc::Status(grpc::StatusCode::CANCELLED, "write failed");
    }
    Pump(lock);
  }

  void OnCancel() override {
    std::unique_lock<std::mutex> lock(mu_);
    finish_ = true;
    dropping_ = true;  // the write in flight, if any, still owns front()
    status_ = grpc::Status(grpc::StatusCode::CANCELLED, "cancelled");
    Pump(lock);
  }

  void OnDone() override {
    { std::lock_guard<std::mutex> lock(mu_); }
    delete this;
  }

 private:
  void Pump(std::unique_lock<std::mutex>& lock) {
    if (finished_) return;
    if (finish_ && !writing_ && (queue_.empty() || dropping_)) {
      finished_ = true;
      queue_.clear();
      Finish(status_);
      return;
    }
    if (!reading_ && !finish_ && queue_.size() <= kMaxQueued) {
      reading_ = true;
      StartRead(&read_);
    }
    if (!writing_ && !queue_.empty() && !dropping_) {
      writing_ = true;
      const grpc::ByteBuffer* next = &queue_.front();
      lock.unlock();
      StartWrite(next);
    }
  }

  const Templates* const templates_;
  grpc::ByteBuffer read_;   // the read path's only
  EpisodeRequest request_;  // the read path's only
  uint32_t steps_ = 0;      // the read path's only
  std::mutex mu_;
  std::deque<grpc::ByteBuffer> queue_;
  bool reading_ = true;
  bool writing_ = false;
  bool finish_ = false;
  bool finished_ = false;
  bool dropping_ = false;  // an error: the queued answers are not written
  grpc::Status status_;
};

class EchoService final
    : public wentwrong::v1::AnomalyService::WithRawCallbackMethod_StreamEpisode<
          wentwrong::v1::AnomalyService::Service> {
 public:
  explicit EchoService(const Templates* templates) : templates_(templates) {}
  grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* StreamEpisode(
      grpc::CallbackServerContext*) override {
    return new EchoReactor(templates_);
  }

 private:
  const Templates* const templates_;
};

int Usage(const char* problem) {
  std::fprintf(stderr,
               "stream_echo_server: %s\nusage: stream_echo_server [--address "
               "HOST:PORT] [--port-file PATH] [--engines a,b,...] "
               "[--classes N]\n",
               problem);
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  // Blocked before gRPC starts its threads, so that they inherit the mask
  // and main alone takes SIGTERM and SIGINT (sigwait below).
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  EchoOptions o;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (i + 1 >= argc) return Usage(("no value for " + flag).c_str());
    const std::string value = argv[++i];
    if (flag == "--address") {
      o.address = value;
    } else if (flag == "--port-file") {
      o.port_file = value;
    } else if (flag == "--engines") {
      o.engines = absl::StrSplit(value, ',', absl::SkipEmpty());
    } else if (flag == "--classes") {
      o.classes = std::atoi(value.c_str());
      if (o.classes < 1 || o.classes > 1000) {
        return Usage("--classes must be 1 .. 1000");
      }
    } else {
      return Usage(("unknown flag " + flag).c_str());
    }
  }
  const Templates templates = MakeTemplates(o);
  EchoService service(&templates);
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(o.address, grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr || port == 0) {
    std::fprintf(stderr, "stream_echo_server: cannot listen on %s\n",
                 o.address.c_str());
    return 1;
  }
  if (!o.port_file.empty()) {
    std::ofstream(o.port_file) << port << "\n";
  }
  std::printf("stream_echo_server listening on port %d\n", port);
  std::fflush(stdout);
  // Until SIGTERM or SIGINT.
  int received = 0;
  sigwait(&signals, &received);
  server->Shutdown();
  return 0;
}
