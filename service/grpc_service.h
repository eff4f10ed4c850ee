// The gRPC AnomalyService (callback API): StreamEpisode through one
// EpisodeReactor per stream, Identify and ListModels as unary reactors.
// The methods are raw (ByteBuffer in and out, service/raw_messages.h): a
// request that does not parse ends its call with INVALID_ARGUMENT saying
// so, counted in wentwrong_malformed_messages_total{method}.
// Each call's `authorization: Bearer <token>` metadata is checked first
// (StreamEpisode and Identify need scope stream, ListModels, ListHistory,
// GetHistory and SummarizeHistory read, Feedback label): a
// refused call ends at once with UNAUTHENTICATED or PERMISSION_DENIED.
#pragma once

#include "grpcpp/grpcpp.h"
#include "service/security/gate.h"
#include "service/security/limits.h"
#include "service/service_core.h"
#include "service/stream_reactor.h"
#include "wentwrong/v1/service.grpc.pb.h"

namespace wentwrong::service {

using RawAnomalyService =
    v1::AnomalyService::WithRawCallbackMethod_StreamEpisode<
        v1::AnomalyService::WithRawCallbackMethod_Identify<
            v1::AnomalyService::WithRawCallbackMethod_ListModels<
                v1::AnomalyService::WithRawCallbackMethod_ListHistory<
                    v1::AnomalyService::WithRawCallbackMethod_GetHistory<
                        v1::AnomalyService::WithRawCallbackMethod_Feedback<
                            v1::AnomalyService::
                                WithRawCallbackMethod_SummarizeHistory<
                                    v1::AnomalyService::Service>>>>>>>;

class AnomalyServiceImpl final : public RawAnomalyService {
 public:
  // `core`, `streams`, `gate` and `limits` must outlive the gRPC server
  // this is registered with. A stream takes its lease under `limits`
  // before it begins (refused: it ends at once with RESOURCE_EXHAUSTED
  // naming the limit); an Identify is charged one message.
  AnomalyServiceImpl(ServiceCore* core, StreamRegistry* streams,
                     const security::Gate* gate, security::Limits* limits)
      : core_(core), streams_(streams), gate_(gate), limits_(limits) {}

  grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* StreamEpisode(
      grpc::CallbackServerContext* context) override;

  // Runs the episode on the callback thread: RunIdentify's answer, or the
  // session's error status.
  grpc::ServerUnaryReactor* Identify(grpc::CallbackServerContext* context,
                                     const grpc::ByteBuffer* request,
                                     grpc::ByteBuffer* response) override;

  grpc::ServerUnaryReactor* ListModels(grpc::CallbackServerContext* context,
                                       const grpc::ByteBuffer* request,
                                       grpc::ByteBuffer* response) override;

  // The episode store's history (scope read) and feedback (scope label):
  // service/store/history.h on the callback thread.
  grpc::ServerUnaryReactor* ListHistory(grpc::CallbackServerContext* context,
                                        const grpc::ByteBuffer* request,
                                        grpc::ByteBuffer* response) override;
  grpc::ServerUnaryReactor* GetHistory(grpc::CallbackServerContext* context,
                                       const grpc::ByteBuffer* request,
                                       grpc::ByteBuffer* response) override;
  grpc::ServerUnaryReactor* Feedback(grpc::CallbackServerContext* context,
                                     const grpc::ByteBuffer* request,
                                     grpc::ByteBuffer* response) override;
  grpc::ServerUnaryReactor* SummarizeHistory(
      grpc::CallbackServerContext* context, const grpc::ByteBuffer* request,
      grpc::ByteBuffer* response) override;

 private:
  // The caller's principal if it may use `scope`, else the refusal.
  absl::StatusOr<security::Principal> Authorize(
      const grpc::CallbackServerContext& context, security::Scope scope) const;

  ServiceCore* const core_;
  StreamRegistry* const streams_;
  const security::Gate* const gate_;
  security::Limits* const limits_;
};

}  // namespace wentwrong::service
