// The gRPC AnomalyService (callback API): StreamEpisode through one
// EpisodeReactor per stream, Identify and ListModels as unary reactors.
#pragma once

#include "grpcpp/grpcpp.h"
#include "service/security/limits.h"
#include "service/service_core.h"
#include "service/stream_reactor.h"
#include "wentwrong/v1/service.grpc.pb.h"

namespace wentwrong::service {

class AnomalyServiceImpl final : public v1::AnomalyService::CallbackService {
 public:
  // `core`, `streams` and `limits` must outlive the gRPC server this is
  // registered with. A stream takes its lease under `limits` before it
  // begins (refused: it ends at once with RESOURCE_EXHAUSTED naming the
  // limit); an Identify is charged one message.
  AnomalyServiceImpl(ServiceCore* core, StreamRegistry* streams,
                     security::Limits* limits)
      : core_(core), streams_(streams), limits_(limits) {}

  grpc::ServerBidiReactor<v1::EpisodeRequest, v1::EpisodeResponse>*
  StreamEpisode(grpc::CallbackServerContext* context) override;

  // Runs the episode on the callback thread: RunIdentify's answer, or the
  // session's error status.
  grpc::ServerUnaryReactor* Identify(grpc::CallbackServerContext* context,
                                     const v1::IdentifyRequest* request,
                                     v1::IdentifyResponse* response) override;

  grpc::ServerUnaryReactor* ListModels(
      grpc::CallbackServerContext* context,
      const v1::ListModelsRequest* request,
      v1::ListModelsResponse* response) override;

 private:
  ServiceCore* const core_;
  StreamRegistry* const streams_;
  security::Limits* const limits_;
};

}  // namespace wentwrong::service
